// node --test tests/client/js/: where the trial bar goes (study/client/static/js/layout.js),
// on every scenario the package ships.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import { DESKTOP, TRIAL_BAR, coveredPieces, desktopLayout, desktopPitchDeg, elevationDeg, panelPose, participantPieces, placeTrialBar, sightPoints, toParticipant } from '../../../study/client/static/js/layout.js';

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

// Desktop mode: page sizes from the tests' 640 x 400 to a full-HD screen, a 4:3 and a portrait one.
const PAGES = [[640, 400], [1280, 720], [1366, 768], [1440, 900], [1920, 1080], [1024, 768], [800, 1280]];

test('on a screen a bar turning with the view found no clear place in 7 shipped scenarios', () => {
  // the rule before the strip: the bar in the 3-D view, within 20 degrees of its middle
  const turning = { ...TRIAL_BAR, azimuthLimitDeg: 20 };
  const covering = SCENARIOS.filter((s) => !placeTrialBar(s, 1.6, turning).clear).map((s) => s.id);
  assert.deepEqual(covering, ['S04', 'S07', 'S13', 'S15', 'S18', 'S45', 'S48']);
});

test('in desktop mode the bar has a strip of the page below the 3-D view, at every page size', () => {
  for (const [width, height] of PAGES) {
    const { scene, strip, bar } = desktopLayout(width, height);
    const where = `${width} x ${height}`;
    assert.equal(scene.y + scene.height, strip.y, where); // the strip starts where the view ends
    assert.equal(strip.y + strip.height, height, where);
    assert.ok(bar.y >= strip.y && bar.y + bar.height <= strip.y + strip.height, where); // the bar is in the strip, not over the view
    assert.ok(bar.x >= 0 && bar.x + bar.width <= width, where);
    assert.ok(Math.abs(bar.width / bar.height - TRIAL_BAR.width / TRIAL_BAR.height) < 0.05, where); // drawn undistorted
    assert.ok(strip.height >= DESKTOP.stripMinPx && scene.height >= height / 2, where);
    // with no trial on the screen (instructions, questionnaire) the view takes the page
    const whole = desktopLayout(width, height, false);
    assert.deepEqual([whole.scene.height, whole.strip.height], [height, 0], where);
  }
});

test('in desktop mode, in every shipped scenario, the view frames every object, its label, the goal and the start', () => {
  const hfov = (DESKTOP.hfovDeg * Math.PI) / 180;
  for (const s of SCENARIOS) {
    for (const eye of EYES) {
      for (const [width, height] of PAGES) {
        const { vfovDeg } = desktopLayout(width, height);
        const pitch = desktopPitchDeg(s, eye, vfovDeg);
        const half = vfovDeg / 2 - DESKTOP.marginDeg;
        for (const { id, point } of sightPoints(s)) {
          const where = `${s.id} at ${eye} m on ${width} x ${height}: ${id}`;
          const elevation = elevationDeg(point, eye);
          assert.ok(elevation >= pitch - half && elevation <= pitch + half, `${where} at ${elevation.toFixed(1)} deg, the view ${(pitch - half).toFixed(1)}..${(pitch + half).toFixed(1)}`);
          // the yaw is the observer's: the scenarios keep every object within 45 degrees of it
          assert.ok(Math.abs(Math.atan2(point[0], -point[2])) <= hfov / 2, where);
        }
      }
    }
  }
});

test('a desktop view keeps its preferred pitch when the scene fits, and centres a scene that does not', () => {
  const far = { observer: { x: 0, y: 0, yaw: 0 }, start: { x: 9, y: 1, yaw: 0 }, goal: { x: 12, y: -1 }, obstacles: [] };
  assert.equal(desktopPitchDeg(far, 1.6, 56), DESKTOP.preferredPitchDeg);
  const near = { ...far, start: { x: 1.2, y: 0, yaw: 0 } }; // the robot starts at the observer's feet
  const pitch = desktopPitchDeg(near, 1.6, 56);
  assert.ok(pitch < DESKTOP.preferredPitchDeg);
  const low = elevationDeg(toParticipant(near.observer, 1.2, 0, 0), 1.6);
  assert.ok(low >= pitch - 28 + DESKTOP.marginDeg - 1e-9);
});
