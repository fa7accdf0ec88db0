// The participant's inputs: the controllers' trigger (WebXR's select events), A/X and B/Y
// (polled each XR frame), and on a desktop the mouse (drag to look, click to point) and
// keys. Each press becomes a target for the core, with when it went down: a pointing press
// counts on its release, at what the ray points at then.
import * as THREE from 'three';
import { Pointer, pulse } from './pointer.js';

const A_BUTTON = 4; // A (right) or X (left)
const B_BUTTON = 5; // B (right) or Y (left)

/**
 * stage: stage.js; pick(raycaster): what a ray points at ({kind, id} or null);
 * pickables(): what can be pointed at now (meshes); press(target, downAt): hand a press to
 * the app, true when it did something (then the controller pulses); keyTarget(key): the
 * target of a key.
 */
export function setUpInput(stage, { pick, pickables, press, keyTarget, now = () => performance.now() }) {
  const { renderer, camera, look } = stage;
  const raycaster = new THREE.Raycaster();
  const pointer = new THREE.Vector2();
  const controllers = [];

  for (let i = 0; i < 2; i += 1) {
    const controller = renderer.xr.getController(i);
    const pointer = new Pointer(controller);
    const handle = new THREE.Mesh(new THREE.CylinderGeometry(0.018, 0.024, 0.12, 16), new THREE.MeshStandardMaterial({ color: 0x374151 }));
    handle.rotation.x = Math.PI / 2;
    handle.position.z = 0.05;
    controller.add(handle);
    const entry = { controller, pointer, source: null, downAt: [], selectAt: null, pulses: 0 };
    controller.addEventListener('connected', (event) => {
      entry.source = event.data;
    });
    controller.addEventListener('disconnected', () => {
      entry.source = null;
    });
    controller.addEventListener('selectstart', () => {
      entry.selectAt = now();
    });
    controller.addEventListener('selectend', () => {
      const downAt = entry.selectAt ?? now();
      entry.selectAt = null;
      if (press(aimed(controller), downAt)) buzz(entry);
    });
    stage.scene.add(controller);
    controllers.push(entry);
  }

  function aimed(controller) {
    controller.updateMatrixWorld(true);
    raycaster.setFromXRController(controller);
    return pick(raycaster);
  }

  function buzz(entry) {
    if (pulse(entry.source)) entry.pulses += 1;
  }

  /**
   * Each XR frame: each connected controller's ray points at what can be pressed now
   * (room: {x, z}, the centre of the room the rays end in); returns [{hand, target, length}].
   */
  function pointControllers(room) {
    const list = pickables();
    return controllers.map((entry) => {
      entry.pointer.ray.visible = Boolean(entry.source);
      const target = entry.source ? entry.pointer.update(raycaster, list, room) : null;
      return { hand: entry.source?.handedness ?? null, target, length: entry.pointer.length, pulses: entry.pulses };
    });
  }

  /** Each XR frame: A and B count when they go down. */
  function pollControllers() {
    const t = now();
    for (const entry of controllers) {
      const gamepad = entry.source?.gamepad;
      if (!gamepad) continue;
      for (const index of [A_BUTTON, B_BUTTON]) {
        const down = Boolean(gamepad.buttons[index]?.pressed);
        const wasDown = entry.downAt[index] !== undefined;
        if (down && !wasDown) {
          entry.downAt[index] = t;
          if (press({ kind: 'key', id: index === A_BUTTON ? 'a' : 'b' }, t)) buzz(entry);
        } else if (!down && wasDown) {
          delete entry.downAt[index];
        }
      }
    }
  }

  function setPointer(clientX, clientY) {
    const rect = renderer.domElement.getBoundingClientRect();
    pointer.set(((clientX - rect.left) / rect.width) * 2 - 1, -((clientY - rect.top) / rect.height) * 2 + 1);
    camera.updateMatrixWorld(true);
    raycaster.setFromCamera(pointer, camera);
  }

  /** What a click at (x, y) CSS pixels would point at: {kind, id} or null. */
  function pickAt(x, y) {
    setPointer(x, y);
    return pick(raycaster);
  }

  function hoverAt(x, y) {
    const target = pickAt(x, y);
    const id = target?.kind === 'button' ? target.id : null;
    for (const panel of [stage.big, stage.bar]) panel.setHover(panel.hitMeshes.has(id) ? id : null);
    renderer.domElement.style.cursor = target ? 'pointer' : 'grab';
  }

  const el = renderer.domElement;
  let drag = null;
  el.addEventListener('pointerdown', (e) => {
    drag = { x: e.clientX, y: e.clientY, moved: false, yaw: look.yaw, pitch: look.pitch, at: now() };
    el.setPointerCapture(e.pointerId);
  });
  el.addEventListener('pointermove', (e) => {
    if (!drag) return hoverAt(e.clientX, e.clientY);
    const dx = e.clientX - drag.x;
    const dy = e.clientY - drag.y;
    if (Math.abs(dx) + Math.abs(dy) > 5) drag.moved = true;
    if (drag.moved) {
      look.yaw = drag.yaw + dx * 0.004;
      look.pitch = Math.max(-1.2, Math.min(1.2, drag.pitch + dy * 0.004));
      stage.applyLook();
    }
  });
  el.addEventListener('pointerup', (e) => {
    if (drag && !drag.moved) press(pickAt(e.clientX, e.clientY), drag.at);
    drag = null;
  });
  const keysDown = new Map();
  // Keys are the scene's shortcuts only when no control has the focus: on a form field, a
  // radio or a button (the 2-D page, the desktop toolbar) Space and Enter are the control's.
  const typing = (e) => e.target instanceof Element && e.target.closest('input, textarea, select, button, #page, #controls') !== null;
  window.addEventListener('keydown', (e) => {
    if (typing(e) || !keyTarget(e.key)) return;
    e.preventDefault();
    if (!e.repeat) keysDown.set(e.key, now());
  });
  window.addEventListener('keyup', (e) => {
    const downAt = keysDown.get(e.key);
    keysDown.delete(e.key);
    if (typing(e) || downAt === undefined) return;
    press(keyTarget(e.key), downAt);
  });
  window.addEventListener('resize', () => stage.resize());

  return { pollControllers, pointControllers, pickAt };
}
