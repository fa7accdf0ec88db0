// node --test tests/client/js/: the headset's kinematics and lidar (study/client/static/js/sim.js).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { Lidar, NO_HIT, sectorRayIndex, unicycleStep, wrapAngle } from '../../../study/client/static/js/sim.js';

test('wrapAngle maps into (-pi, pi] and keeps pi', () => {
  assert.equal(wrapAngle(Math.PI), Math.PI);
  assert.equal(wrapAngle(-Math.PI), Math.PI);
  assert.equal(wrapAngle(0.5), 0.5);
  assert.ok(Math.abs(wrapAngle(3 * Math.PI / 2) + Math.PI / 2) < 1e-15);
  assert.ok(Math.abs(wrapAngle(-7) - (-7 + 2 * Math.PI)) < 1e-15);
  assert.ok(Math.abs(wrapAngle(13) - (13 - 4 * Math.PI)) < 1e-14);
});

test('unicycleStep moves along the heading, then turns, in place', () => {
  const pose = { x: 1, y: 2, yaw: Math.PI / 2 };
  const out = unicycleStep(pose, 0.5, 1.0, 0.1, pose);
  assert.equal(out, pose);
  assert.ok(Math.abs(out.x - 1) < 1e-15);
  assert.ok(Math.abs(out.y - 2.05) < 1e-15);
  assert.ok(Math.abs(out.yaw - (Math.PI / 2 + 0.1)) < 1e-15);
});

test('a ray that hits nothing reads exactly the range and no hit', () => {
  const lidar = new Lidar([], 360, 6.0);
  const d = new Float64Array(360);
  const h = new Int32Array(360);
  lidar.cast({ x: 0, y: 0, yaw: 0 }, d, h);
  assert.ok(d.every((v) => v === 6.0));
  assert.ok(h.every((v) => v === NO_HIT));
});

test('a box ahead and a circle behind are hit at their surfaces; ray 0 is the heading', () => {
  const obstacles = [
    { id: 'o1', shape: 'box', x: 2, y: 0, yaw: 0, length: 1, width: 1 },
    { id: 'o2', shape: 'circle', x: -3, y: 0, yaw: 0, length: 1, width: 1 },
  ];
  const lidar = new Lidar(obstacles);
  const d = new Float64Array(360);
  const h = new Int32Array(360);
  lidar.cast({ x: 0, y: 0, yaw: 0 }, d, h);
  assert.ok(Math.abs(d[0] - 1.5) < 1e-12);
  assert.equal(h[0], 0);
  assert.ok(Math.abs(d[180] - 2.5) < 1e-12);
  assert.equal(h[180], 1);
  assert.equal(h[90], NO_HIT);
  // turned by 90 degrees, the box is at ray 270 (clockwise from the heading)
  lidar.cast({ x: 0, y: 0, yaw: Math.PI / 2 }, d, h);
  assert.equal(h[270], 0);
  assert.ok(Math.abs(d[270] - 1.5) < 1e-12);
});

test('a sensor inside an obstacle reads 0 on every ray', () => {
  const lidar = new Lidar([{ id: 'o1', shape: 'circle', x: 0, y: 0, yaw: 0, length: 1, width: 1 }]);
  const d = new Float64Array(360);
  const h = new Int32Array(360);
  lidar.cast({ x: 0.1, y: 0, yaw: 0 }, d, h);
  assert.ok(d.every((v) => v === 0));
  assert.ok(h.every((v) => v === 0));
});

test('sector 0 is centred on the heading: rays 348..359, 0..11', () => {
  const index = sectorRayIndex(360, 15);
  assert.deepEqual(Array.from(index.subarray(0, 24)), [...Array(12).keys()].map((i) => 348 + i).concat([...Array(12).keys()]));
  assert.deepEqual(Array.from(index.subarray(24, 48)), [...Array(24).keys()].map((i) => 12 + i));
});
