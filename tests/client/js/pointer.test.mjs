// node --test tests/client/js/: XR pointing feedback (study/client/static/js/pointer.js) and
// the pointed-at highlight of world.js, with three.js in node (no renderer).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import * as THREE from 'three';
import { PRESS_PULSE, Pointer, ROOM_RADIUS_M, pulse, rayLength } from '../../../study/client/static/js/pointer.js';
import { TrialScene } from '../../../study/client/static/js/world.js';

const close = (a, b, tol = 1e-9) => Math.abs(a - b) <= tol;

test('a ray that hits something is drawn to the hit', () => {
  assert.ok(close(rayLength({ x: 0, y: 1.2, z: 0 }, { x: 0, y: 0, z: -1 }, 2.5), 2.5));
});

test('a ray that hits nothing ends on the floor, or where it leaves the room', () => {
  const down = { x: 0, y: -Math.SQRT1_2, z: -Math.SQRT1_2 };
  assert.ok(close(rayLength({ x: 0, y: 1.2, z: 0 }, down, null), 1.2 * Math.SQRT2));
  // level: out to the room's edge, 30 m from the centre, far beyond the old 4 m ray
  assert.ok(close(rayLength({ x: 0, y: 1.2, z: 0 }, { x: 0, y: 0, z: -1 }, null), ROOM_RADIUS_M));
  assert.ok(close(rayLength({ x: 10, y: 1.2, z: 0 }, { x: 1, y: 0, z: 0 }, null), ROOM_RADIUS_M - 10));
  assert.ok(close(rayLength({ x: 0, y: 1.2, z: 0 }, { x: 0, y: 1, z: 0 }, null), ROOM_RADIUS_M));
  // a hit beyond the floor point does not make the ray go through the floor
  assert.ok(close(rayLength({ x: 0, y: 1.2, z: 0 }, down, 9), 1.2 * Math.SQRT2));
});

test('the pointer finds the object it points at, draws its ray there, and the scene outlines it', () => {
  const shipped = JSON.parse(readFileSync(new URL('../../../data/design/scenarios.json', import.meta.url)));
  const scenario = shipped.scenarios.find((s) => s.id === 'S09');
  const root = new THREE.Group();
  const scene = new TrialScene(root, scenario, 360, 6.0, { stopTexture: new THREE.Texture() });
  root.updateMatrixWorld(true);
  const o = scenario.obstacles[0];
  const target = new THREE.Vector3(o.x, o.height * 0.5, -o.y);
  const controller = new THREE.Group();
  const from = target.clone().add(new THREE.Vector3(0, 0.5, 3));
  controller.position.copy(from);
  controller.lookAt(target); // an Object3D's lookAt points its +z; a controller points -z
  controller.rotateY(Math.PI);
  const pointer = new Pointer(controller);
  const got = pointer.update(new THREE.Raycaster(), scene.pickables());
  assert.deepEqual(got, { kind: 'object', id: o.id });
  assert.ok(pointer.length > 1 && pointer.length <= from.distanceTo(target), pointer.length);
  assert.equal(pointer.ray.scale.z, pointer.length);
  assert.ok(pointer.cursor.visible);
  scene.setHighlight(got.id);
  const shown = [...scene.objects].filter(([, entry]) => entry.highlight.visible).map(([id]) => id);
  assert.deepEqual(shown, [o.id]);
  scene.setHighlight(null);
  assert.ok([...scene.objects.values()].every((entry) => !entry.highlight.visible));
  // turned away from everything: no target, no cursor, the ray runs to the room's end
  controller.rotateY(Math.PI);
  controller.rotateX(0.3);
  assert.equal(pointer.update(new THREE.Raycaster(), scene.pickables()), null);
  assert.ok(!pointer.cursor.visible && pointer.length > 4);
});

test('a press pulses a controller that has an actuator, and is silent on one without', () => {
  const pulses = [];
  const source = { gamepad: { hapticActuators: [{ pulse: (v, ms) => (pulses.push([v, ms]), Promise.resolve(true)) }] } };
  assert.equal(pulse(source), true);
  assert.deepEqual(pulses, [[PRESS_PULSE.intensity, PRESS_PULSE.durationMs]]);
  assert.equal(pulse({ gamepad: { hapticActuators: [] } }), false);
  assert.equal(pulse({ gamepad: {} }), false);
  assert.equal(pulse(null), false);
});
