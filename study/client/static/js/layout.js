// Where the trial bar goes: a pure function of the trial's scenario and the observer's eye
// height (no three.js, no DOM), so node tests it on every shipped scenario and the Python
// tests drive it through node and check its answer against the recorded robot paths.
//
// Frame: the participant's own (the XR reference space): x right, y up, -z straight ahead,
// the eye at (0, eyeHeight, 0) looking along the observer's yaw. World (x, y) maps into it as
// the app's placeObserver does: right = (sin yaw, -cos yaw), ahead = (cos yaw, sin yaw).

const DEG = Math.PI / 180;

/** The trial bar: its size (m), distance from the eye (m) and the direction it prefers. */
export const TRIAL_BAR = Object.freeze({
  width: 1.1,
  height: 0.42,
  distance: 1.1,
  preferredAzimuthDeg: 0,
  preferredElevationDeg: -28,
  // Comfortable head directions: a panel lower than 60 degrees or further aside than 70
  // degrees is not read without turning the body.
  azimuthLimitDeg: 70,
  elevationRangeDeg: [-60, 10],
  // Clearance between the panel's edge and the scene, as an angle seen from the eye.
  marginDeg: 2,
});

/** What the participant must see of the scene, in metres (the app draws these). */
export const SCENE_EXTENT = Object.freeze({
  robotRadius: 0.25,
  // The robot's path is not known before it drives: the policy keeps it within 1 m of the
  // straight start -> goal segment in every shipped scenario (checked against the recorded
  // paths by tests/client/js/test_layout_check.py); 1.25 m more covers the robot's body.
  pathHalfWidth: 1.25,
  goalRadius: 0.36,
  goalHeight: 0.12,
  // The stop sign (0.45 m, centred 1.25 m above the robot) and the rank labels (0.32 m,
  // centred 0.3 m above an object) are part of what must stay uncovered.
  signTop: 1.25 + 0.23,
  labelLift: 0.3 + 0.17,
  // the robot's body with its lidar mast (world.js makeRobot)
  robotTop: 0.4,
});

const CIRCLE = 16;
const GRID_DEG = 2;

/** A world (x, y, height) point in the participant's frame, as [x, y, z]. */
export function toParticipant(observer, x, y, height) {
  const dx = x - observer.x;
  const dy = y - observer.y;
  const c = Math.cos(observer.yaw);
  const s = Math.sin(observer.yaw);
  return [dx * s - dy * c, height, -(dx * c + dy * s)];
}

function ring(cx, cy, radius, heights, out, sides = CIRCLE) {
  // a polygon around the circle (its edges outside it), at each height
  const r = radius / Math.cos(Math.PI / sides);
  for (let i = 0; i < sides; i += 1) {
    const a = (2 * Math.PI * i) / sides;
    for (const h of heights) out.push([cx + r * Math.cos(a), cy + r * Math.sin(a), h]);
  }
  return out;
}

/**
 * The scene as convex pieces (each a list of world [x, y, height] corners): every object
 * with its rank label above it, the goal ring, and the corridor the robot drives in with
 * its stop sign. `extent` overrides SCENE_EXTENT's figures.
 */
export function scenePieces(scenario, extent = SCENE_EXTENT) {
  const pieces = [];
  for (const o of scenario.obstacles) {
    const top = o.height + extent.labelLift;
    const corners = [];
    if (o.shape === 'circle') {
      ring(o.x, o.y, Math.max(o.length / 2, 0.17), [0, top], corners);
    } else {
      const c = Math.cos(o.yaw);
      const s = Math.sin(o.yaw);
      const hl = o.length / 2;
      const hw = Math.max(o.width / 2, 0.001);
      for (const [u, v] of [[hl, hw], [hl, -hw], [-hl, hw], [-hl, -hw]]) {
        for (const h of [0, top]) corners.push([o.x + u * c - v * s, o.y + u * s + v * c, h]);
      }
      // the label (0.32 m wide) may be wider than a thin object
      ring(o.x, o.y, 0.17, [o.height + 0.13, top], corners, 8);
    }
    pieces.push({ kind: 'object', id: o.id, corners });
  }
  pieces.push({ kind: 'goal', id: 'goal', corners: ring(scenario.goal.x, scenario.goal.y, extent.goalRadius, [0, extent.goalHeight], []) });
  const path = [];
  ring(scenario.start.x, scenario.start.y, extent.pathHalfWidth, [0, extent.signTop], path);
  ring(scenario.goal.x, scenario.goal.y, extent.pathHalfWidth, [0, extent.signTop], path);
  pieces.push({ kind: 'path', id: 'path', corners: path });
  return pieces;
}

/** The unit direction (participant frame) at azimuth `az` (right of ahead) and elevation `el`, radians. */
export function direction(az, el) {
  return [Math.sin(az) * Math.cos(el), Math.sin(el), -Math.cos(az) * Math.cos(el)];
}

function dot(a, b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/**
 * A panel of `width` x `height` m, `distance` m from the eye at (azimuth, elevation) and
 * facing the eye: its centre, its three.js rotation (order YXZ) and its axes.
 */
export function panelPose(az, el, { width, height, distance }, eyeHeight) {
  const forward = direction(az, el);
  const right = [Math.cos(az), 0, Math.sin(az)];
  const up = [-Math.sin(el) * Math.sin(az), Math.cos(el), Math.sin(el) * Math.cos(az)];
  return {
    position: { x: distance * forward[0], y: eyeHeight + distance * forward[1], z: distance * forward[2] },
    rotation: { x: el, y: -az, z: 0, order: 'YXZ' },
    azimuthDeg: az / DEG,
    elevationDeg: el / DEG,
    width,
    height,
    distance,
    forward,
    right,
    up,
  };
}

/**
 * The piece's outline on the panel's plane, as seen from the eye: its corners projected
 * (a central projection keeps a convex piece convex), the part behind the eye cut off.
 * Points are relative to the eye, in the panel's (right, up) coordinates in metres.
 */
function projected(pose, points) {
  const near = 0.05;
  const depth = points.map((p) => dot(p, pose.forward));
  const kept = [];
  for (let i = 0; i < points.length; i += 1) {
    if (depth[i] >= near) kept.push(points[i]);
    else {
      for (let j = 0; j < points.length; j += 1) {
        if (depth[j] < near) continue;
        const t = (near - depth[i]) / (depth[j] - depth[i]);
        kept.push(points[i].map((v, k) => v + (points[j][k] - v) * t));
      }
    }
  }
  return kept.map((p) => {
    const scale = pose.distance / dot(p, pose.forward);
    return [dot(p, pose.right) * scale, dot(p, pose.up) * scale];
  });
}

function hull(points) {
  const sorted = points.slice().sort((a, b) => a[0] - b[0] || a[1] - b[1]);
  if (sorted.length < 3) return sorted;
  const cross = (o, a, b) => (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
  const lower = [];
  for (const p of sorted) {
    while (lower.length >= 2 && cross(lower[lower.length - 2], lower[lower.length - 1], p) <= 0) lower.pop();
    lower.push(p);
  }
  const upper = [];
  for (let i = sorted.length - 1; i >= 0; i -= 1) {
    const p = sorted[i];
    while (upper.length >= 2 && cross(upper[upper.length - 2], upper[upper.length - 1], p) <= 0) upper.pop();
    upper.push(p);
  }
  return lower.slice(0, -1).concat(upper.slice(0, -1));
}

/** Whether a convex polygon ([u, v] corners in order) and the rectangle |u| <= hw, |v| <= hh overlap (separating axes). */
function overlapsRect(polygon, hw, hh) {
  const n = polygon.length;
  if (n === 0) return false;
  let uMin = Infinity;
  let uMax = -Infinity;
  let vMin = Infinity;
  let vMax = -Infinity;
  for (const [u, v] of polygon) {
    if (u < uMin) uMin = u;
    if (u > uMax) uMax = u;
    if (v < vMin) vMin = v;
    if (v > vMax) vMax = v;
  }
  if (uMax < -hw || uMin > hw || vMax < -hh || vMin > hh) return false;
  for (let i = 0; i < n; i += 1) {
    const a = polygon[i];
    const b = polygon[(i + 1) % n];
    const nu = b[1] - a[1];
    const nv = a[0] - b[0];
    // the polygon lies on one side of its edge; the rectangle's nearest corner decides
    const edge = nu * a[0] + nv * a[1];
    const rectReach = Math.abs(nu) * hw + Math.abs(nv) * hh;
    let inside = 0;
    for (const [u, v] of polygon) inside += nu * u + nv * v - edge;
    if (inside > 0 ? edge - rectReach > 0 : edge + rectReach < 0) return false;
  }
  return true;
}

/**
 * The pieces (participant-frame [x, y, z] corner lists) a panel at `pose` would cover,
 * with `marginDeg` of clearance around its edges: [] when it covers none; with `first`,
 * at most the first one found.
 */
export function coveredPieces(pose, pieces, eyeHeight, marginDeg = 0, first = false) {
  const margin = pose.distance * Math.tan(marginDeg * DEG);
  const hw = pose.width / 2 + margin;
  const hh = pose.height / 2 + margin;
  // Seen from the eye, the panel lies within `reach` of its centre direction, a piece within
  // its own angular radius of its axis: pieces further apart than both cannot overlap it.
  const reach = Math.atan(Math.hypot(hw, hh) / pose.distance);
  const covered = [];
  for (const piece of eyePieces(pieces, eyeHeight)) {
    const apart = Math.acos(Math.max(-1, Math.min(1, dot(piece.axis, pose.forward))));
    if (apart > reach + piece.radius) continue;
    if (overlapsRect(hull(projected(pose, piece.relative)), hw, hh)) {
      covered.push(piece.piece);
      if (first) break;
    }
  }
  return covered;
}

const eyeCache = new WeakMap();

/** Each piece relative to the eye, with the axis and angular radius of a cone holding it. */
function eyePieces(pieces, eyeHeight) {
  const cached = eyeCache.get(pieces);
  if (cached && cached.eyeHeight === eyeHeight) return cached.list;
  const list = pieces.map((piece) => {
    const relative = piece.points.map(([x, y, z]) => [x, y - eyeHeight, z]);
    const units = relative.map((p) => {
      const n = Math.hypot(p[0], p[1], p[2]) || 1;
      return [p[0] / n, p[1] / n, p[2] / n];
    });
    const sum = units.reduce((a, u) => [a[0] + u[0], a[1] + u[1], a[2] + u[2]], [0, 0, 0]);
    const n = Math.hypot(sum[0], sum[1], sum[2]);
    // a piece around the eye (directions summing to nothing) is in every direction
    const axis = n > 1e-9 ? sum.map((v) => v / n) : [0, 0, -1];
    const radius = n > 1e-9 ? Math.max(...units.map((u) => Math.acos(Math.max(-1, Math.min(1, dot(u, axis)))))) : Math.PI;
    return { piece, relative, axis, radius };
  });
  eyeCache.set(pieces, { eyeHeight, list });
  return list;
}

/** The scene's pieces in the participant's frame: {kind, id, points: [[x, y, z], ...]}. */
export function participantPieces(scenario, extent = SCENE_EXTENT) {
  const observer = scenario.observer;
  return scenePieces(scenario, extent).map((piece) => ({
    kind: piece.kind,
    id: piece.id,
    points: piece.corners.map(([x, y, h]) => toParticipant(observer, x, y, h)),
  }));
}

/**
 * Where the trial bar goes for `scenario` seen from `eyeHeight` m: the direction nearest the
 * preferred one (below the line of sight, straight ahead) from which the bar covers no
 * object, label, goal, robot path or stop sign, with the margin. Searched on a 2-degree grid
 * within the comfortable range; `clear` is false (and the least covering direction is
 * returned) only if no direction is free. Returns panelPose(...) plus {clear, covered}.
 */
export function placeTrialBar(scenario, eyeHeight, panel = TRIAL_BAR) {
  const pieces = participantPieces(scenario);
  const [elLow, elHigh] = panel.elevationRangeDeg;
  const candidates = [];
  for (let az = -panel.azimuthLimitDeg; az <= panel.azimuthLimitDeg; az += GRID_DEG) {
    for (let el = elLow; el <= elHigh; el += GRID_DEG) {
      const cost = Math.abs(az - panel.preferredAzimuthDeg) + 1.5 * Math.abs(el - panel.preferredElevationDeg);
      candidates.push({ az, el, cost });
    }
  }
  candidates.sort((a, b) => a.cost - b.cost || a.az - b.az || a.el - b.el);
  for (const { az, el } of candidates) {
    const pose = panelPose(az * DEG, el * DEG, panel, eyeHeight);
    if (coveredPieces(pose, pieces, eyeHeight, panel.marginDeg, true).length === 0) return { ...pose, clear: true, covered: [] };
  }
  let best = null;
  for (const { az, el } of candidates) {
    const pose = panelPose(az * DEG, el * DEG, panel, eyeHeight);
    const covered = coveredPieces(pose, pieces, eyeHeight, panel.marginDeg).map((p) => p.id);
    if (!best || covered.length < best.covered.length) best = { ...pose, clear: false, covered };
  }
  return best;
}

// -- desktop mode -------------------------------------------------------------------------
//
// On a screen the panels turn with the view, so no direction of a bar in the room is clear
// in every scenario (where the robot's corridor passes close in front of the observer, it
// fills the middle of the view down to its lower edge). So on a screen the trial bar is not
// in the 3-D view at all: it has a strip of the page below it, and the view is tilted to
// frame what the participant must see.

/** The desktop page: the 3-D view's horizontal field of view, the bar's strip, the framing. */
export const DESKTOP = Object.freeze({
  // wider than the 90 degrees the scenarios place every object and the robot's path in
  // (the scenario file's observer_fov_deg)
  hfovDeg: 100,
  // the strip below the view: a fifth of the page's height, between these bounds (CSS px)
  stripFraction: 0.2,
  stripMinPx: 96,
  stripMaxPx: 220,
  // the bar stands this far inside the strip's top and bottom (CSS px)
  barInsetPx: 6,
  // the view's pitch when the scene leaves it free to choose (a little down, at the scene),
  // and the pitches it may take (on a 0.5 degree grid)
  preferredPitchDeg: -7,
  pitchRangeDeg: [-45, 10],
  // what must be seen stays this far inside the view's edges
  marginDeg: 1,
  // how tall the view may grow to frame a scene that does not fit (a wide angle beyond it)
  maxVfovDeg: 80,
});

/**
 * The page of `width` x `height` CSS px in desktop mode: `scene`, the 3-D view's box (the
 * page above the strip), `strip`, the strip along the bottom, `bar`, the trial bar's box in
 * it (its own aspect, centred, as tall as the strip less its inset), each {x, y, width,
 * height}; and the view's vertical field of view `vfovDeg` for DESKTOP.hfovDeg across the
 * scene's box. `withStrip` false (no trial on screen): the view takes the whole page.
 */
export function desktopLayout(width, height, withStrip = true, desktop = DESKTOP, panel = TRIAL_BAR) {
  const stripHeight = withStrip ? Math.round(Math.min(desktop.stripMaxPx, Math.max(desktop.stripMinPx, desktop.stripFraction * height), height / 2)) : 0;
  const sceneHeight = height - stripHeight;
  const barWidth = Math.min(width, Math.round(((stripHeight - 2 * desktop.barInsetPx) * panel.width) / panel.height));
  const barHeight = Math.round((barWidth * panel.height) / panel.width);
  const aspect = width / sceneHeight;
  const vfovDeg = (2 * Math.atan(Math.tan((desktop.hfovDeg * DEG) / 2) / aspect)) / DEG;
  return {
    scene: { x: 0, y: 0, width, height: sceneHeight },
    strip: { x: 0, y: sceneHeight, width, height: stripHeight },
    bar: { x: Math.round((width - barWidth) / 2), y: sceneHeight + Math.round((stripHeight - barHeight) / 2), width: barWidth, height: barHeight },
    vfovDeg,
  };
}

/**
 * What the participant must see of `scenario` on a screen, as participant-frame pieces
 * ({kind, id, points}): every object with its rank label, the goal ring and the robot at
 * its start (the corridor it drives lies between these and the observer's feet, so it is
 * not asked to fit whole).
 */
export function sightPieces(scenario, extent = SCENE_EXTENT) {
  const pieces = participantPieces(scenario, extent).filter((piece) => piece.kind !== 'path');
  const { x, y } = scenario.start;
  const robot = ring(x, y, extent.robotRadius, [0, extent.robotTop], []).map(([px, py, h]) => toParticipant(scenario.observer, px, py, h));
  pieces.push({ kind: 'robot', id: 'robot', points: robot });
  return pieces;
}

/**
 * A participant-frame point seen by the desktop camera (at the eye, looking along -z
 * pitched `pitch` radians up, as three.js's camera with rotation order YXZ and yaw 0) as
 * normalised device coordinates [x, y] (-1..1 across the view), or null behind the eye.
 */
export function viewPoint(point, eyeHeight, pitch, tanHalfV, aspect) {
  const y = point[1] - eyeHeight;
  const c = Math.cos(pitch);
  const s = Math.sin(pitch);
  const up = c * y + s * point[2];
  const ahead = s * y - c * point[2];
  if (ahead <= 0.05) return null;
  return [point[0] / ahead / (tanHalfV * aspect), up / ahead / tanHalfV];
}

/**
 * The desktop view of `scenario` from `eyeHeight` in the 3-D view of `layout`
 * (desktopLayout): {pitchDeg, vfovDeg}, the pitch nearest the preferred one at which every
 * sight piece is whole in the view with the margin, at the layout's field of view; where
 * no pitch frames them all, the view widens (1 degree at a time, up to maxVfovDeg) until
 * one does, and at the widest the pitch that leaves the least outside.
 */
export function desktopView(scenario, eyeHeight, layout, desktop = DESKTOP) {
  const points = sightPieces(scenario).flatMap((piece) => piece.points);
  const aspect = layout.scene.width / layout.scene.height;
  const pitches = [];
  for (let step = 0; step <= 2 * (desktop.preferredPitchDeg - desktop.pitchRangeDeg[0]); step += 1) {
    for (const pitch of [desktop.preferredPitchDeg - step / 2, desktop.preferredPitchDeg + step / 2]) {
      if (pitch >= desktop.pitchRangeDeg[0] && pitch <= desktop.pitchRangeDeg[1] && !pitches.includes(pitch)) pitches.push(pitch);
    }
  }
  const outside = (pitchDeg, vfovDeg) => {
    const tanHalfV = Math.tan((vfovDeg * DEG) / 2);
    const marginY = Math.tan(desktop.marginDeg * DEG) / tanHalfV;
    const marginX = marginY / aspect;
    let worst = 0;
    for (const point of points) {
      const p = viewPoint(point, eyeHeight, pitchDeg * DEG, tanHalfV, aspect);
      if (!p) return Infinity;
      worst = Math.max(worst, Math.abs(p[0]) - (1 - marginX), Math.abs(p[1]) - (1 - marginY));
    }
    return worst;
  };
  const fovs = [layout.vfovDeg];
  for (let vfovDeg = Math.floor(layout.vfovDeg) + 1; vfovDeg <= desktop.maxVfovDeg; vfovDeg += 1) fovs.push(vfovDeg);
  for (const vfovDeg of fovs) {
    const pitchDeg = pitches.find((pitch) => outside(pitch, vfovDeg) <= 0);
    if (pitchDeg !== undefined) return { pitchDeg, vfovDeg };
  }
  const vfovDeg = fovs[fovs.length - 1];
  let best = { pitchDeg: desktop.preferredPitchDeg, outside: Infinity };
  for (const pitchDeg of pitches) {
    const out = outside(pitchDeg, vfovDeg);
    if (out < best.outside) best = { pitchDeg, outside: out };
  }
  return { pitchDeg: best.pitchDeg, vfovDeg };
}
