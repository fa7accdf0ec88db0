// node --test tests/client/js/: the page in desktop mode (study/client/static/js/layout.js's
// desktopLayout and desktopView): the trial bar in the strip below the 3-D view covers
// nothing of the scene, and the view shows every object, the goal and the robot whole, in
// every shipped scenario. The check projects the scene with three.js's own camera, set up
// as stage.js sets it up, onto the page (CSS px).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import * as THREE from 'three';
import { DESKTOP, TRIAL_BAR, desktopLayout, desktopView, participantPieces, placeTrialBar, sightPieces, toParticipant, viewPoint } from '../../../study/client/static/js/layout.js';

const SCENARIOS = JSON.parse(readFileSync(new URL('../../../data/design/scenarios.json', import.meta.url))).scenarios;
const DEG = Math.PI / 180;
const EYE = 1.6; // a desktop's eye height (stage.js)
// the browser tests' page (tests/client/conftest.py VIEWPORT), then common screens, 4:3 and portrait
const TESTS_PAGE = [640, 400];
const PAGES = [TESTS_PAGE, [1280, 720], [1366, 768], [1440, 900], [1920, 1080], [1024, 768], [800, 1280]];
const COVERING_BEFORE = ['T1', 'S05', 'S11', 'S15', 'S20', 'S23', 'S24', 'S28', 'S33', 'S38', 'S41', 'S47'];

/** three.js's camera as stage.js sets it on a screen: at the eye, yaw 0, rotation order YXZ. */
function cameraFor(rect, vfovDeg, pitchDeg) {
  const camera = new THREE.PerspectiveCamera(vfovDeg, rect.width / rect.height, 0.05, 60);
  camera.position.set(0, EYE, 0);
  camera.rotation.order = 'YXZ';
  camera.rotation.set(pitchDeg * DEG, 0, 0);
  camera.updateMatrixWorld(true);
  return camera;
}

/** The page box (CSS px: left, right, top, bottom) of participant-frame points drawn in `rect`; points behind the eye are pushed to its near side. */
function pageBox(camera, rect, points) {
  const box = { left: Infinity, right: -Infinity, top: Infinity, bottom: -Infinity };
  const v = new THREE.Vector3();
  for (const [x, y, z] of points) {
    v.set(x, y, z).applyMatrix4(camera.matrixWorldInverse);
    v.z = Math.min(v.z, -0.05);
    v.applyMatrix4(camera.projectionMatrix);
    const px = rect.x + ((v.x + 1) / 2) * rect.width;
    const py = rect.y + ((1 - v.y) / 2) * rect.height;
    Object.assign(box, { left: Math.min(box.left, px), right: Math.max(box.right, px), top: Math.min(box.top, py), bottom: Math.max(box.bottom, py) });
  }
  return box;
}

const rectBox = (r) => ({ left: r.x, right: r.x + r.width, top: r.y, bottom: r.y + r.height });
const clipped = (a, b) => ({ left: Math.max(a.left, b.left), right: Math.min(a.right, b.right), top: Math.max(a.top, b.top), bottom: Math.min(a.bottom, b.bottom) });
const meet = (a, b) => a.left < b.right && b.left < a.right && a.top < b.bottom && b.top < a.bottom;
const within = (a, b) => a.left >= b.left && a.right <= b.right && a.top >= b.top && a.bottom <= b.bottom;

/**
 * The scene as `camera` draws it in `rect`: each sight piece (objects with their labels,
 * the goal, the robot at its start) and the robot's corridor, as {id, kind, box, seen},
 * `seen` the part of its page box inside the 3-D view.
 */
function drawnPieces(scenario, camera, rect) {
  const pieces = [...sightPieces(scenario), ...participantPieces(scenario).filter((p) => p.kind === 'path')];
  return pieces.map((p) => {
    const box = pageBox(camera, rect, p.points);
    return { id: p.id, kind: p.kind, box, seen: clipped(box, rectBox(rect)) };
  });
}

/** Desktop mode now: the 3-D view above the strip, the bar in the strip, the view framed by desktopView. */
function stripLayout(scenario, [width, height]) {
  const layout = desktopLayout(width, height);
  const { pitchDeg, vfovDeg } = desktopView(scenario, EYE, layout);
  const camera = cameraFor(layout.scene, vfovDeg, pitchDeg);
  return { view: rectBox(layout.scene), bar: rectBox(layout.bar), pieces: drawnPieces(scenario, camera, layout.scene) };
}

/**
 * Desktop mode before the strip: the 3-D view the whole page, the bar a panel in it within
 * 20 degrees of its middle (placeTrialBar), the view tilted down until the bar's lower edge
 * was 2 degrees inside it.
 */
function inViewLayout(scenario, [width, height]) {
  const view = { x: 0, y: 0, width, height };
  const vfovDeg = (2 * Math.atan(Math.tan((DESKTOP.hfovDeg * DEG) / 2) / (width / height))) / DEG;
  const placed = placeTrialBar(scenario, EYE, { ...TRIAL_BAR, azimuthLimitDeg: 20 });
  const lowerEdgeDeg = placed.elevationDeg - Math.atan(placed.height / 2 / placed.distance) / DEG;
  const pitchDeg = Math.min(-0.12 / DEG, lowerEdgeDeg + vfovDeg / 2 - 2);
  const camera = cameraFor(view, vfovDeg, pitchDeg);
  const middle = [placed.position.x, placed.position.y, placed.position.z];
  const corners = [];
  for (const a of [-1, 1]) for (const b of [-1, 1]) corners.push(middle.map((v, k) => v + ((a * placed.width) / 2) * placed.right[k] + ((b * placed.height) / 2) * placed.up[k]));
  return { view: rectBox(view), bar: pageBox(camera, view, corners), pieces: drawnPieces(scenario, camera, view) };
}

/** What of the scene the bar covers on the page: the ids of the pieces whose seen box meets the bar's. */
function coveredOnPage({ bar, pieces }) {
  return pieces.filter((p) => p.seen.left < p.seen.right && p.seen.top < p.seen.bottom && meet(p.seen, bar)).map((p) => p.id);
}

test('before the strip, the bar in the view covered the scene on the tests\' page in 12 shipped scenarios', () => {
  const covering = SCENARIOS.filter((s) => coveredOnPage(inViewLayout(s, TESTS_PAGE)).length > 0).map((s) => s.id);
  assert.deepEqual(covering, COVERING_BEFORE);
});

test('in desktop mode the bar covers nothing of the scene, in every shipped scenario, at every page size', () => {
  for (const page of PAGES) {
    for (const s of SCENARIOS) {
      const drawn = stripLayout(s, page);
      const where = `${s.id} on ${page.join(' x ')}`;
      assert.deepEqual(coveredOnPage(drawn), [], where);
      assert.ok(!meet(drawn.bar, drawn.view), where); // nor anything else drawn in the 3-D view
    }
  }
});

test('in desktop mode the view shows every object with its label, the goal and the robot whole, in every shipped scenario', () => {
  for (const page of PAGES) {
    for (const s of SCENARIOS) {
      const drawn = stripLayout(s, page);
      for (const piece of drawn.pieces) {
        if (piece.kind === 'path') continue; // the corridor reaches towards the observer's feet
        const b = piece.box;
        assert.ok(within(b, drawn.view), `${s.id} on ${page.join(' x ')}: ${piece.id} at x ${b.left.toFixed(0)}..${b.right.toFixed(0)}, y ${b.top.toFixed(0)}..${b.bottom.toFixed(0)}, the view ${JSON.stringify(drawn.view)}`);
      }
    }
  }
});

test('the strip runs along the page\'s bottom, below the view, and holds the bar undistorted', () => {
  for (const [width, height] of PAGES) {
    const { scene, strip, bar } = desktopLayout(width, height);
    const where = `${width} x ${height}`;
    assert.equal(scene.y + scene.height, strip.y, where);
    assert.equal(strip.y + strip.height, height, where);
    assert.ok(within(rectBox(bar), rectBox(strip)), where);
    assert.ok(Math.abs(bar.width / bar.height - TRIAL_BAR.width / TRIAL_BAR.height) < 0.05, where);
    assert.ok(strip.height >= DESKTOP.stripMinPx && scene.height >= height / 2, where);
    // with no trial on the screen (instructions, questionnaire) the view takes the page
    const whole = desktopLayout(width, height, false);
    assert.deepEqual([whole.scene.height, whole.strip.height], [height, 0], where);
  }
});

test('a desktop view keeps its preferred pitch and field of view when the scene fits, and tilts or widens when it does not', () => {
  const layout = desktopLayout(...TESTS_PAGE);
  const far = { observer: { x: 0, y: 0, yaw: 0 }, start: { x: 9, y: 1, yaw: 0 }, goal: { x: 12, y: -1 }, obstacles: [] };
  assert.deepEqual(desktopView(far, EYE, layout), { pitchDeg: DESKTOP.preferredPitchDeg, vfovDeg: layout.vfovDeg });
  const near = { ...far, start: { x: 1.5, y: 0, yaw: 0 } }; // the robot starts close to the observer's feet
  const tilted = desktopView(near, EYE, layout);
  assert.ok(tilted.pitchDeg < DESKTOP.preferredPitchDeg && tilted.vfovDeg === layout.vfovDeg, JSON.stringify(tilted));
  const nearer = { ...far, start: { x: 0.9, y: 0, yaw: 0 } }; // and a goal far off: no pitch frames both
  const widened = desktopView(nearer, EYE, layout);
  assert.ok(widened.vfovDeg > layout.vfovDeg, JSON.stringify(widened));
});

test('viewPoint projects as three.js\'s camera does', () => {
  const rect = { x: 0, y: 0, width: 640, height: 304 };
  const camera = cameraFor(rect, 59, -17);
  for (const point of [toParticipant({ x: 0, y: 0, yaw: 0 }, 3, 1, 0.2), [0.5, 0.3, -2], [-1, 2.5, -4]]) {
    const mine = viewPoint(point, EYE, -17 * DEG, Math.tan((59 * DEG) / 2), rect.width / rect.height);
    const theirs = new THREE.Vector3(...point).project(camera);
    assert.ok(Math.abs(mine[0] - theirs.x) < 1e-9 && Math.abs(mine[1] - theirs.y) < 1e-9, `${mine} vs ${theirs.x},${theirs.y}`);
  }
});
