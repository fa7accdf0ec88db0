// node --test tests/client/js/: where the trial bar goes (study/client/static/js/layout.js),
// on every scenario the package ships.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import { TRIAL_BAR, coveredPieces, panelPose, participantPieces, placeTrialBar, toParticipant } from '../../../study/client/static/js/layout.js';

const SHIPPED = JSON.parse(readFileSync(new URL('../../../data/design/scenarios.json', import.meta.url)));
const SCENARIOS = SHIPPED.scenarios;
// standing eye heights from a short to a tall participant
const EYES = [1.5, 1.6, 1.75];

test('the shipped file has the 50 scenarios (2 training, 48 study)', () => {
  assert.equal(SCENARIOS.length, 50);
});

test('the world maps into the participant frame as the app places the observer', () => {
  const observer = { x: 1, y: 2, yaw: Math.PI / 2 }; // looking along world +y
  const ahead = toParticipant(observer, 1, 5, 0.5);
  assert.ok(Math.abs(ahead[0]) < 1e-12 && ahead[1] === 0.5 && Math.abs(ahead[2] + 3) < 1e-12);
  const right = toParticipant(observer, 3, 2, 0); // world +x is the observer's right
  assert.ok(Math.abs(right[0] - 2) < 1e-12 && Math.abs(right[2]) < 1e-12);
});

test('a panel faces the eye: its axes are orthonormal and its normal points back at the eye', () => {
  const pose = panelPose(0.4, -0.5, TRIAL_BAR, 1.6);
  const { forward: f, right: r, up: u } = pose;
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  for (const [a, b] of [[f, r], [f, u], [r, u]]) assert.ok(Math.abs(dot(a, b)) < 1e-12);
  for (const a of [f, r, u]) assert.ok(Math.abs(dot(a, a) - 1) < 1e-12);
  const centre = [pose.position.x, pose.position.y - 1.6, pose.position.z];
  assert.ok(Math.abs(dot(centre, f) - TRIAL_BAR.distance) < 1e-12);
});

test('the old fixed bar (straight ahead, 31 degrees down) covered the scene in many shipped scenarios', () => {
  // 0.95 m high, 1.1 m ahead: what the app drew before the layout, seen from 1.6 m
  const old = panelPose(0, Math.atan2(0.95 - 1.6, 1.1), { ...TRIAL_BAR, distance: Math.hypot(0.65, 1.1) }, 1.6);
  let goals = 0;
  let scenes = 0;
  for (const s of SCENARIOS) {
    const covered = coveredPieces(old, participantPieces(s), 1.6);
    if (covered.length) scenes += 1;
    if (covered.some((p) => p.kind === 'goal')) goals += 1;
  }
  assert.ok(goals >= 9, `the old bar covered the goal in ${goals} scenarios`);
  assert.ok(scenes >= goals);
});

test('in every shipped scenario, at every standing eye height, the bar covers nothing of the scene', () => {
  for (const s of SCENARIOS) {
    for (const eye of EYES) {
      const bar = placeTrialBar(s, eye);
      assert.ok(bar.clear, `${s.id} at ${eye} m: the bar covers ${bar.covered.join(', ')}`);
      assert.deepEqual(coveredPieces(bar, participantPieces(s), eye, TRIAL_BAR.marginDeg), []);
      assert.ok(Math.abs(bar.azimuthDeg) <= TRIAL_BAR.azimuthLimitDeg);
      assert.ok(bar.elevationDeg >= TRIAL_BAR.elevationRangeDeg[0] && bar.elevationDeg <= TRIAL_BAR.elevationRangeDeg[1]);
    }
  }
});

test('a scene clear of the preferred direction keeps the bar there', () => {
  const s = { observer: { x: 0, y: 0, yaw: 0 }, start: { x: 9, y: 5, yaw: 0 }, goal: { x: 11, y: 5 }, obstacles: [] };
  const bar = placeTrialBar(s, 1.6);
  assert.equal(bar.azimuthDeg, TRIAL_BAR.preferredAzimuthDeg);
  assert.equal(bar.elevationDeg, TRIAL_BAR.preferredElevationDeg);
});

test('an object right under the preferred direction moves the bar off it', () => {
  const o = { id: 'o1', class: 'box', shape: 'box', x: 2.2, y: 0, yaw: 0, length: 0.5, width: 0.5, height: 0.5 };
  const s = { observer: { x: 0, y: 0, yaw: 0 }, start: { x: 9, y: 5, yaw: 0 }, goal: { x: 11, y: 5 }, obstacles: [o] };
  const preferred = panelPose(0, (TRIAL_BAR.preferredElevationDeg * Math.PI) / 180, TRIAL_BAR, 1.6);
  assert.deepEqual(coveredPieces(preferred, participantPieces(s), 1.6).map((p) => p.id), ['o1']);
  const bar = placeTrialBar(s, 1.6);
  assert.ok(bar.clear);
  assert.notDeepEqual([bar.azimuthDeg, bar.elevationDeg], [TRIAL_BAR.preferredAzimuthDeg, TRIAL_BAR.preferredElevationDeg]);
});
