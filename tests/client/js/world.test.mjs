// node --test tests/client/js/: the scene's look (study/client/static/js/world.js), built
// with three.js in node from a shipped scenario (no renderer: what is drawn, and how).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import * as THREE from 'three';
import { LOOK, TrialScene, depthAwareSign, outlineWidth } from '../../../study/client/static/js/world.js';

const SHIPPED = JSON.parse(readFileSync(new URL('../../../data/design/scenarios.json', import.meta.url)));
const scenario = SHIPPED.scenarios.find((s) => s.id === 'S09');

function build() {
  return new TrialScene(new THREE.Group(), scenario, 360, 6.0, { eyeHeight: 1.6, stopTexture: new THREE.Texture() });
}

const rgb = (hex) => [((hex >> 16) & 255) / 255, ((hex >> 8) & 255) / 255, (hex & 255) / 255];
const apart = (a, b) => Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);

test('the robot -> goal line has a colour of its own, unlike either kind of ray', () => {
  const scene = build();
  const line = rgb(scene.goalLine.material.color.getHex());
  assert.ok(apart(line, LOOK.freeRay) > 0.4, 'the goal line looks like a free ray');
  assert.ok(apart(line, LOOK.hitRay) > 0.4, 'the goal line looks like a hit ray');
  assert.ok(scene.goalLine.material.isLineDashedMaterial);
});

test('free rays are faint and fade along the ray; hit rays are stronger; the fan writes no depth', () => {
  const scene = build();
  const distances = new Float64Array(360).fill(6);
  const hits = new Int32Array(360).fill(-1);
  hits[10] = 0;
  distances[10] = 1.2;
  scene.updateRays({ x: 0, y: 0, yaw: 0 }, distances, hits);
  const colour = scene.rayLines.geometry.attributes.color;
  assert.equal(colour.itemSize, 4);
  const alpha = (ray, end) => colour.array[8 * ray + 4 * end + 3];
  assert.ok(alpha(0, 0) <= 0.35 && alpha(0, 1) < alpha(0, 0), 'a free ray is faint and fades');
  assert.ok(alpha(10, 0) >= 0.7 && alpha(10, 1) >= 0.7, 'a hit ray stands out');
  const material = scene.rayLines.material;
  assert.ok(material.vertexColors && material.transparent && !material.depthWrite);
});

test('an outline band is never thinner on screen than the minimum, however far its object', () => {
  for (const distance of [1, 3, 5, 7, 9]) {
    for (const importance of [0.001, 0.05, 0.5, 1]) {
      const width = outlineWidth(importance, distance, 1.6);
      const seenRad = (width * 1.6) / (distance * distance + 1.6 * 1.6);
      assert.ok(seenRad >= ((LOOK.minBandDeg * Math.PI) / 180) * (1 - 1e-12), `${distance} m, ${importance}: ${width} m`);
    }
  }
  assert.equal(outlineWidth(0, 5, 1.6), 0);
  assert.equal(outlineWidth(null, 5, 1.6), 0);
  assert.ok(outlineWidth(1, 2, 1.6) > outlineWidth(0.2, 2, 1.6), 'near, the width still says the importance');
  assert.ok(Math.abs(outlineWidth(1, 2, 1.6) - 0.16) < 1e-12);
});

test('the scene widens the thin band of a far object to the minimum', () => {
  const scene = build();
  const far = scenario.obstacles
    .map((o) => ({ o, d: Math.hypot(o.x - scenario.observer.x, o.y - scenario.observer.y) }))
    .sort((a, b) => b.d - a.d)[0];
  scene.setImportance({ [far.o.id]: 0.01 });
  const band = scene.outlines.get(far.o.id);
  assert.ok(band.width > 0.015 + 0.0015, `a ${far.d.toFixed(1)} m object's band is ${band.width} m`);
  assert.equal(band.width, outlineWidth(0.01, far.d, 1.6));
});

test('the stop sign and rank labels are depth-tested, with a faint copy that shows them when hidden', () => {
  const check = (sign, leader) => {
    const roles = new Map();
    sign.traverse((child) => child.material && roles.set(child.userData.role, child));
    const front = roles.get('front');
    const occluded = roles.get('occluded');
    assert.ok(front && front.material.depthTest, 'the sign itself is depth-tested');
    assert.ok(occluded && !occluded.material.depthTest && occluded.material.opacity <= 0.5, 'a faint copy shows through');
    assert.ok(occluded.renderOrder < front.renderOrder, 'the faint copy is drawn first, the sign over it');
    assert.equal(roles.has('leader'), leader);
  };
  const scene = build();
  check(scene.stop, false);
  scene.setRanking(['o1', 'o2'], [new THREE.Texture(), new THREE.Texture()]);
  assert.equal(scene.labels.size, 2);
  for (const label of scene.labels.values()) check(label, true);
  check(depthAwareSign(new THREE.Texture(), 0.3, 0.3), true);
});
