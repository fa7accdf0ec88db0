// The robot's 2-D world on the headset: unicycle kinematics and the 360-ray lidar.
// Pure module (no DOM, no three.js): the same float64 arithmetic, in the same order,
// as the server's study/nav/kinematics.py and study/nav/geometry.py, because the server
// integrates and casts again and refuses a state that disagrees (pose_mismatch,
// lidar_mismatch). World frame: metres, radians, counter-clockwise, yaw 0 along +x.

const TAU = 2 * Math.PI;

/** Wrap an angle into (-pi, pi], as Python's math.remainder(angle, 2 pi) with -pi -> pi. */
export function wrapAngle(angle) {
  let wrapped = angle;
  if (wrapped > Math.PI || wrapped < -Math.PI) {
    wrapped = angle - Math.round(angle / TAU) * TAU;
    // |angle - 2 pi n| is exact when n = +-1 (Sterbenz), so this matches remainder() there.
    if (wrapped > Math.PI) wrapped -= TAU;
    else if (wrapped < -Math.PI) wrapped += TAU;
  }
  return wrapped === -Math.PI ? Math.PI : wrapped;
}

/**
 * One explicit Euler step of the unicycle (protocol section 6): move along the heading,
 * then turn. Writes into `out` (may be `pose` itself) and returns it; no allocation.
 */
export function unicycleStep(pose, v, omega, dt, out = { x: 0, y: 0, yaw: 0 }) {
  const x = pose.x + v * Math.cos(pose.yaw) * dt;
  const y = pose.y + v * Math.sin(pose.yaw) * dt;
  const yaw = wrapAngle(pose.yaw + omega * dt);
  out.x = x;
  out.y = y;
  out.yaw = yaw;
  return out;
}

/** np.fmin / np.fmax: the other operand when one is NaN. */
function fmin(a, b) {
  if (a !== a) return b;
  if (b !== b) return a;
  return a < b ? a : b;
}
function fmax(a, b) {
  if (a !== a) return b;
  if (b !== b) return a;
  return a > b ? a : b;
}

export const NO_HIT = -1;

/**
 * A scenario's obstacles ready for casting. `obstacles` are the protocol's scenario
 * obstacles ({id, shape: "box" | "circle", x, y, yaw, length, width}). Hits are reported
 * by the obstacle's index in that list (`ids[index]` gives its id), nearest first; on an
 * exact tie the first box, then the first circle, wins, as numpy's argmin over the
 * server's rows (boxes first, then circles).
 */
export class Lidar {
  constructor(obstacles, rays = 360, rangeM = 6.0) {
    this.rays = rays;
    this.range = rangeM;
    this.ids = obstacles.map((o) => o.id);
    const boxes = [];
    const circles = [];
    obstacles.forEach((o, i) => (o.shape === 'circle' ? circles : boxes).push([i, o]));
    const nb = boxes.length;
    const nc = circles.length;
    this.nb = nb;
    this.nc = nc;
    // Box frames: rows (cos, sin) and (-sin, cos); centres and half sizes in those frames.
    this.boxIndex = new Int32Array(nb);
    this.boxCos = new Float64Array(nb);
    this.boxSin = new Float64Array(nb);
    this.boxOffX = new Float64Array(nb);
    this.boxOffY = new Float64Array(nb);
    this.boxHalfX = new Float64Array(nb);
    this.boxHalfY = new Float64Array(nb);
    boxes.forEach(([index, o], k) => {
      const c = Math.cos(o.yaw);
      const s = Math.sin(o.yaw);
      this.boxIndex[k] = index;
      this.boxCos[k] = c;
      this.boxSin[k] = s;
      this.boxOffX[k] = c * o.x + s * o.y;
      this.boxOffY[k] = -s * o.x + c * o.y;
      this.boxHalfX[k] = o.length / 2;
      this.boxHalfY[k] = o.width / 2;
    });
    this.circleIndex = new Int32Array(nc);
    this.circleX = new Float64Array(nc);
    this.circleY = new Float64Array(nc);
    this.circleR2 = new Float64Array(nc);
    circles.forEach(([index, o], k) => {
      this.circleIndex[k] = index;
      this.circleX[k] = o.x;
      this.circleY[k] = o.y;
      this.circleR2[k] = (o.length / 2) ** 2;
    });
    // Ray directions relative to the heading: angle i * (2 pi / rays), ray 0 ahead, CCW.
    this.dirX = new Float64Array(rays);
    this.dirY = new Float64Array(rays);
    const step = TAU / rays;
    for (let i = 0; i < rays; i += 1) {
      this.dirX[i] = Math.cos(i * step);
      this.dirY[i] = Math.sin(i * step);
    }
    this.sensorX = new Float64Array(nb);
    this.sensorY = new Float64Array(nb);
    this.offX = new Float64Array(nc);
    this.offY = new Float64Array(nc);
    this.offC = new Float64Array(nc);
  }

  /**
   * Cast every ray from `pose` into `distances` (Float64Array, `rays` long) and `hits`
   * (Int32Array: obstacle index, NO_HIT for none). A ray that hits nothing within range
   * reads exactly the range. No allocation.
   */
  cast(pose, distances, hits) {
    const { nb, nc, rays, range } = this;
    const ch = Math.cos(pose.yaw);
    const sh = Math.sin(pose.yaw);
    for (let k = 0; k < nb; k += 1) {
      const c = this.boxCos[k];
      const s = this.boxSin[k];
      this.sensorX[k] = c * pose.x + s * pose.y - this.boxOffX[k];
      this.sensorY[k] = -s * pose.x + c * pose.y - this.boxOffY[k];
    }
    for (let k = 0; k < nc; k += 1) {
      const ox = pose.x - this.circleX[k];
      const oy = pose.y - this.circleY[k];
      this.offX[k] = ox;
      this.offY[k] = oy;
      this.offC[k] = ox * ox + oy * oy - this.circleR2[k];
    }
    for (let i = 0; i < rays; i += 1) {
      const dx = this.dirX[i];
      const dy = this.dirY[i];
      const wx = ch * dx + -sh * dy;
      const wy = sh * dx + ch * dy;
      let best = Infinity;
      let bestIndex = NO_HIT;
      for (let k = 0; k < nb; k += 1) {
        const c = this.boxCos[k];
        const s = this.boxSin[k];
        const lx = c * wx + s * wy;
        const ly = -s * wx + c * wy;
        const hx = this.boxHalfX[k];
        const hy = this.boxHalfY[k];
        const sx = this.sensorX[k];
        const sy = this.sensorY[k];
        const lowX = (-hx - sx) / lx;
        const highX = (hx - sx) / lx;
        const lowY = (-hy - sy) / ly;
        const highY = (hy - sy) / ly;
        const tNear = Math.max(fmax(fmin(lowX, highX), fmin(lowY, highY)), 0.0);
        const tFar = fmin(fmax(lowX, highX), fmax(lowY, highY));
        const t = tNear <= tFar ? tNear : Infinity;
        if (t < best) {
          best = t;
          bestIndex = this.boxIndex[k];
        }
      }
      for (let k = 0; k < nc; k += 1) {
        const c = this.offC[k];
        let t;
        if (c <= 0) {
          t = 0.0; // the sensor is inside this circle: every ray starts inside it
        } else {
          const b = this.offX[k] * wx + this.offY[k] * wy;
          t = -(b + Math.sqrt(b * b - c));
          if (!(t >= 0)) t = Infinity;
        }
        if (t < best) {
          best = t;
          bestIndex = this.circleIndex[k];
        }
      }
      if (best < range) {
        distances[i] = best;
        hits[i] = bestIndex;
      } else {
        distances[i] = range;
        hits[i] = NO_HIT;
      }
    }
  }
}

/**
 * Ray indices of each sector (docs/navigation.md): sector k holds rays w k - w/2 .. w k + w/2 - 1
 * (mod rays), w = rays / sectors, so sector 0 is centred on the heading. Int32Array of
 * sectors * w entries, sector-major.
 */
export function sectorRayIndex(rays = 360, sectors = 15) {
  const width = Math.floor(rays / sectors);
  const index = new Int32Array(sectors * width);
  for (let k = 0; k < sectors; k += 1) {
    for (let j = 0; j < width; j += 1) {
      const ray = k * width - Math.floor(width / 2) + j;
      index[k * width + j] = ((ray % rays) + rays) % rays;
    }
  }
  return index;
}
