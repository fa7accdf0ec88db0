// XR pointing feedback: a controller's ray drawn to what it points at (or to where it
// leaves the room), the pointed target for highlighting, and a short pulse on a press.
// No allocation per frame: the ray is a unit line scaled to its length.
import * as THREE from 'three';

/** The room the rays end in: the floor disc of world.js's buildRoom (radius, metres). */
export const ROOM_RADIUS_M = 30;

/** The pulse on a registered press: intensity in [0, 1] and duration (ms). */
export const PRESS_PULSE = Object.freeze({ intensity: 0.6, durationMs: 35 });

/**
 * How far to draw a ray from `origin` along the unit `direction` (three world): to the
 * first hit (`hitDistance`, null for none), else to where it meets the floor (y = 0), else
 * to where it leaves the room's disc of `radius` around (`centreX`, `centreZ`).
 */
export function rayLength(origin, direction, hitDistance, centreX = 0, centreZ = 0, radius = ROOM_RADIUS_M) {
  let length = hitDistance ?? Infinity;
  if (direction.y < -1e-9) length = Math.min(length, Math.max(0, -origin.y / direction.y));
  const ox = origin.x - centreX;
  const oz = origin.z - centreZ;
  const a = direction.x * direction.x + direction.z * direction.z;
  if (a > 1e-12) {
    const b = ox * direction.x + oz * direction.z;
    const c = ox * ox + oz * oz - radius * radius;
    const exit = (-b + Math.sqrt(Math.max(0, b * b - a * c))) / a;
    length = Math.min(length, Math.max(0, exit));
  }
  return Number.isFinite(length) ? length : radius;
}

/** One controller's ray and cursor; `update` points it and returns what it points at. */
export class Pointer {
  constructor(controller, color = 0x93c5fd) {
    this.controller = controller;
    const geometry = new THREE.BufferGeometry().setFromPoints([new THREE.Vector3(0, 0, 0), new THREE.Vector3(0, 0, -1)]);
    this.ray = new THREE.Line(geometry, new THREE.LineBasicMaterial({ color, transparent: true, opacity: 0.85 }));
    this.ray.scale.z = 4;
    this.cursor = new THREE.Mesh(new THREE.SphereGeometry(0.012, 12, 8), new THREE.MeshBasicMaterial({ color: 0xffffff, depthTest: false }));
    this.cursor.renderOrder = 10;
    this.cursor.visible = false;
    controller.add(this.ray, this.cursor);
    this.target = null;
    this.length = 4;
  }

  /**
   * Cast from the controller against `pickables` (meshes with userData {kind, id}); draw the
   * ray to the hit or the room's end (`room`: {x, z} of its centre), the cursor on a hit.
   */
  update(raycaster, pickables, room = { x: 0, z: 0 }) {
    this.controller.updateMatrixWorld(true);
    raycaster.setFromXRController(this.controller);
    const hit = raycaster.intersectObjects(pickables, false)[0] ?? null;
    const { origin, direction } = raycaster.ray;
    this.length = rayLength(origin, direction, hit ? hit.distance : null, room.x, room.z);
    this.ray.scale.z = this.length;
    this.cursor.visible = Boolean(hit);
    if (hit) this.cursor.position.set(0, 0, -this.length);
    this.target = hit ? hit.object.userData : null;
    return this.target;
  }
}

/** A short pulse on `inputSource`'s controller where it has a haptic actuator; whether it had. */
export function pulse(inputSource, { intensity, durationMs } = PRESS_PULSE) {
  const actuator = inputSource?.gamepad?.hapticActuators?.[0];
  if (!actuator || typeof actuator.pulse !== 'function') return false;
  actuator.pulse(intensity, durationMs).catch(() => null);
  return true;
}
