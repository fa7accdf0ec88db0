// The three.js stage: renderer, camera, the room under a world root placed at the observer,
// and the two panels (the big one and the trial bar) in the participant's frame.
import * as THREE from 'three';
import { Panel } from './text.js';
import { buildRoom, toThree } from './world.js';
import { TRIAL_BAR, placeTrialBar } from './layout.js';

const EYE_HEIGHT_M = 1.6;
// Desktop view: a 100 degree horizontal field of view, wider than the 90 degrees the
// scenarios place every object and the robot's path in (scenario file observer_fov_deg).
const DESKTOP_HFOV_DEG = 100;
// On a screen the panels turn with the view, so the bar must sit inside it: within 20
// degrees of the middle (the bar is 53 degrees wide), never at the side as in VR.
const DESKTOP_BAR = { ...TRIAL_BAR, azimuthLimitDeg: 20 };
const DESKTOP_PITCH = -0.12; // rad: the desktop view looks a little down, at the scene

function verticalFov(aspect) {
  return (2 * Math.atan(Math.tan((DESKTOP_HFOV_DEG * Math.PI) / 360) / aspect) * 180) / Math.PI;
}

export function createStage(host) {
  const renderer = new THREE.WebGLRenderer({ antialias: true });
  renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
  renderer.setSize(window.innerWidth, window.innerHeight);
  renderer.outputColorSpace = THREE.SRGBColorSpace;
  renderer.xr.enabled = true;
  renderer.xr.setReferenceSpaceType('local-floor');
  host.append(renderer.domElement);

  const scene = new THREE.Scene();
  const aspect = window.innerWidth / window.innerHeight;
  const camera = new THREE.PerspectiveCamera(verticalFov(aspect), aspect, 0.05, 60);
  camera.position.set(0, EYE_HEIGHT_M, 0);
  camera.rotation.order = 'YXZ';
  scene.add(camera);
  // The world under a root that puts the observer at the reference space's origin, looking
  // along -z: recentring moves the origin to the participant, so the observer pose holds.
  const root = new THREE.Group();
  scene.add(root);
  buildRoom(scene, root);
  // Panels live in the participant's frame (the reference space), not the world's.
  const hud = new THREE.Group();
  scene.add(hud);
  const big = new Panel(1.6, 1.0, 700);
  big.group.position.set(0, 1.45, -1.6);
  hud.add(big.group);
  const bar = new Panel(1.1, 0.42, 700);
  bar.group.position.set(0, 0.95, -1.1);
  bar.group.rotation.x = -0.5;
  hud.add(bar.group);
  big.group.visible = false;
  bar.group.visible = false;

  const scratch = new THREE.Vector3();
  const look = { yaw: 0, pitch: DESKTOP_PITCH };
  const stage = {
    renderer, scene, camera, root, hud, big, bar, look, inXR: false,
    /** The world pose of the observer as three: position (x, 0, -y), yaw -> rotation yaw - pi/2. */
    placeObserver(observer) {
      const heading = observer.yaw - Math.PI / 2;
      root.rotation.set(0, -heading, 0);
      toThree(observer.x, observer.y, 0, scratch).applyAxisAngle(THREE.Object3D.DEFAULT_UP, -heading);
      root.position.set(-scratch.x, 0, -scratch.z);
      root.updateMatrixWorld(true);
    },
    /**
     * Put the trial bar where it covers nothing of `scenario` from the eye (layout.js); on
     * a desktop, tilt the view down as far as the bar's lower edge needs.
     */
    placeBar(scenario) {
      const eyeHeight = stage.eyeHeight();
      const placed = placeTrialBar(scenario, eyeHeight, stage.inXR ? TRIAL_BAR : DESKTOP_BAR);
      bar.group.position.set(placed.position.x, placed.position.y, placed.position.z);
      bar.group.rotation.set(placed.rotation.x, placed.rotation.y, 0, placed.rotation.order);
      stage.barPlacement = { azimuthDeg: placed.azimuthDeg, elevationDeg: placed.elevationDeg, clear: placed.clear, covered: placed.covered, eyeHeight };
      if (!stage.inXR) {
        const lowerEdgeDeg = placed.elevationDeg - (Math.atan(placed.height / 2 / placed.distance) * 180) / Math.PI;
        look.pitch = Math.min(DESKTOP_PITCH, ((lowerEdgeDeg + camera.fov / 2 - 2) * Math.PI) / 180);
        stage.applyLook();
      }
    },
    /** The eye's height above the floor (m): the headset's in VR, 1.6 m on a desktop. */
    eyeHeight() {
      if (!renderer.xr.isPresenting) return EYE_HEIGHT_M;
      const head = renderer.xr.getCamera();
      head.updateMatrixWorld(true);
      const y = head.matrixWorld.elements[13];
      return y > 0.5 && y < 2.5 ? y : EYE_HEIGHT_M; // not tracked yet: a standing adult
    },
    barPlacement: null,
    /** Desktop: the camera and the panels turn with the view (a screen has no lectern to look past). */
    applyLook() {
      camera.rotation.set(look.pitch, look.yaw, 0);
      hud.rotation.y = stage.inXR ? 0 : look.yaw;
      hud.updateMatrixWorld(true);
    },
    resize() {
      camera.aspect = window.innerWidth / window.innerHeight;
      camera.fov = verticalFov(camera.aspect);
      camera.updateProjectionMatrix();
      renderer.setSize(window.innerWidth, window.innerHeight);
    },
    /** Where the participant points from: the head (camera) in three world coordinates. */
    aimOrigin() {
      const head = renderer.xr.isPresenting ? renderer.xr.getCamera() : camera;
      head.updateMatrixWorld(true);
      return new THREE.Vector3().setFromMatrixPosition(head.matrixWorld);
    },
    panelSizes() {
      return { big: { W: big.canvas.width, H: big.canvas.height }, bar: { W: bar.canvas.width, H: bar.canvas.height } };
    },
  };
  return stage;
}
