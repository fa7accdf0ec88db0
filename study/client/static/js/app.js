// The participant app's wiring: the link's messages, the participant's presses and the
// clock go into the HeadsetCore (core.js); its frames go out on the link, its view into the
// screens (screens/), the trial's scene (trialview.js) and the 2-D page. See
// docs/participant-client.md.
import * as THREE from 'three';
import { HeadsetCore } from './core.js';
import { Samples } from './outbox.js';
import { Link } from './link.js';
import { labelTexture, loadFonts } from './text.js';
import { showDemographics, showFreeform, showFormProblem } from './forms.js';
import { createStage } from './stage.js';
import { setUpInput } from './input.js';
import { TrialView } from './trialview.js';
import { animates, screenFor } from './screens/index.js';
import { pageFor } from './screens/page.js';
import { dotsFrame } from './screens/dots.js';
import { Controls, announce, pressables } from './access.js';

const params = new URLSearchParams(location.search);
const TOKEN = params.get('token') ?? '';
const STORE_KEY = `xvr.client.outbox.${TOKEN}`;
const DOTS_MS = 600;

const stage = createStage(document.getElementById('scene'));
const frameWork = new Samples(8192);
const pointingWork = new Samples(8192);
const stepRoundTrip = new Samples(4096);
const log = [];
let core = null;
let link = null;
let input = null;
let trialView = null;
let view = null;
let shown = { big: null, bar: null, scene: false };
let drawnVersion = -1;
let wakeTimer = null;
let wakeAt = null;
let dots = 0;
let lastDotsAt = 0;
let xrFrames = 0;
let lastError = null;
let formShown = null;
let controls = null; // desktop: the scene's pressables as buttons (access.js)
let pointing = []; // XR: what each controller points at, this frame
let barPlacedFor = null; // the trial (and XR or not) the trial bar was placed for
let firstFrame = true;

function logEvent(text) {
  log.push(`${(performance.now() / 1000).toFixed(3)} ${text}`);
  if (log.length > 200) log.shift();
}

// -- the core's answers -----------------------------------------------------------------

/** Send what the core said to send, and bring the screens to its view. */
function apply(result) {
  for (const frame of result.frames) link.send(frame);
  if (result.roundTripMs !== null && result.roundTripMs !== undefined) stepRoundTrip.add(result.roundTripMs);
  if (result.frames.length) save();
  if (result.restart) restartLink();
  const previous = view;
  view = result.view;
  if (previous?.phase !== view.phase) {
    logEvent(`phase ${view.phase}`);
    if ((view.phase === 'demographics' || view.phase === 'freeform') && stage.renderer.xr.getSession()) {
      stage.renderer.xr.getSession().end(); // typing needs the 2-D page; the participant comes back after it
    }
  }
  if (view.lastError && view.lastError !== previous?.lastError) logEvent(`error ${view.lastError.code}: ${view.lastError.reason}`);
  if (view.version !== drawnVersion) draw();
  schedule(view.wakeAt);
}

function save() {
  try {
    localStorage.setItem(STORE_KEY, JSON.stringify(core));
  } catch {
    /* private mode or full: the session still runs, a reload starts a new connection */
  }
}

/** Wake the core when it has something due (the next state, the end of the hold): timers, not frames, so slow frames cannot stretch the drive. */
function schedule(at) {
  if (at === wakeAt) return;
  clearTimeout(wakeTimer);
  wakeAt = at;
  if (at === null) return;
  wakeTimer = setTimeout(() => {
    wakeAt = null;
    apply(core.tick(performance.now()));
  }, Math.max(0, at - performance.now()));
}

function draw() {
  drawnVersion = view.version;
  shown = screenFor(view, { ...stage.panelSizes(), dots: dotsFrame(dots) });
  for (const [panel, spec] of [[stage.big, shown.big], [stage.bar, shown.bar]]) {
    panel.group.visible = Boolean(spec);
    if (spec) panel.draw(spec);
  }
  drawPage();
  drawAccess();
}

// Desktop: the live region says what the panel says; the toolbar lists what can be pressed.
function drawAccess() {
  if (!controls) return;
  const desktop = view.mode === 'desktop';
  controls.container.hidden = !desktop;
  const spec = shown.bar ?? shown.big;
  announce(document.getElementById('announce'), desktop && spec ? [spec.kicker, spec.title, spec.body].filter(Boolean).join('. ') : '');
  const t = view.trial;
  const ranking = t && view.phase === 'ranking' && !t.rankingSent ? t.ranking : null;
  controls.update(desktop ? pressables([shown.big, shown.bar], t ? t.message.scenario.obstacles : [], ranking) : []);
}

/** Outline what is pointed at: a panel button drawn hovered, an object in the ranking boxed. */
function showPointed(target) {
  const button = target?.kind === 'button' ? target.id : null;
  for (const panel of [stage.big, stage.bar]) panel.setHover(panel.hitMeshes.has(button) ? button : null);
  trialView.scene?.setHighlight(target?.kind === 'object' && view.phase === 'ranking' ? target.id : null);
}

// The 2-D page: status and Enter VR (xr mode), forms (both modes).
function drawPage() {
  const page = pageFor(view, stage.inXR);
  const formHost = document.getElementById('form-host');
  const form = view.form;
  if (page.showForm && formShown !== form.message) {
    formShown = form.message;
    const submit = (answers) => apply(core.press({ kind: 'form', id: form.kind, answers }, performance.now()));
    (form.kind === 'demographics' ? showDemographics : showFreeform)(formHost, form.message, submit);
  }
  if (!form) formShown = null;
  if (page.showForm) showFormProblem(formHost, page.problem);
  formHost.hidden = !page.showForm;
  const status = document.getElementById('status');
  status.textContent = page.status;
  status.hidden = page.showForm || !page.status;
  document.getElementById('enter-vr').hidden = !page.showEnter;
  document.getElementById('page').hidden = !page.showPage;
  document.body.dataset.phase = view.phase;
}

// -- pointing ---------------------------------------------------------------------------

function pickables() {
  const list = [];
  for (const panel of [stage.big, stage.bar]) if (panel.group.visible) for (const mesh of panel.hitMeshes.values()) list.push(mesh);
  if (view?.phase === 'ranking') list.push(...trialView.pickables());
  return list;
}

function pick(raycaster) {
  const hits = raycaster.intersectObjects(pickables(), false);
  return hits.length ? hits[0].object.userData : null;
}

const KEYS = { ' ': 'a', a: 'a', A: 'a', Backspace: 'b', r: 'b', R: 'b', Enter: 'confirm' };

function keyTarget(key) {
  if (/^[1-9]$/.test(key)) return { kind: 'key', id: 'digit', value: Number(key) };
  return KEYS[key] ? { kind: 'key', id: KEYS[key] } : null;
}

/** What a press can change; a press that changed it (or sent something) was registered. */
function progress(v) {
  const t = v?.trial;
  const q = v?.questionnaire;
  return [v?.phase, v?.instructionsSent, t?.ranking?.length, t?.revisions, t?.rankingSent, q?.index, q?.sent, JSON.stringify(q?.answers ?? null)].join('|');
}

/** Hand a press to the core; true when it registered (the controller then pulses). */
function press(target, downAt) {
  const before = progress(view);
  const result = core.press(target, performance.now(), downAt);
  apply(result);
  return result.frames.length > 0 || progress(view) !== before;
}

// -- the frame loop ---------------------------------------------------------------------

// One frame; an exception is logged and the loop goes on (three's loop would stop at it,
// freezing the participant's view).
function frame(time, xrFrame) {
  try {
    drawFrame(xrFrame);
  } catch (error) {
    lastError = { code: 'frame', reason: String(error?.stack ?? error) };
    logEvent(`frame error: ${error}`);
  }
}

function drawFrame(xrFrame) {
  const now = performance.now();
  if (xrFrame) {
    xrFrames += 1;
    input.pollControllers();
    const started = performance.now();
    pointing = input.pointControllers({ x: stage.root.position.x, z: stage.root.position.z });
    showPointed(pointing.find((p) => p.target)?.target ?? null);
    pointingWork.add(performance.now() - started);
  }
  const moving = view.trial && (view.phase === 'driving' || view.phase === 'hold');
  const start = performance.now();
  apply(core.tick(now));
  trialView.update(view, now, shown.scene);
  if (moving) frameWork.add(performance.now() - start);
  const placeKey = view.trial ? `${view.trial.key}|${stage.inXR}` : null;
  if (placeKey && placeKey !== barPlacedFor && trialView.scene) {
    barPlacedFor = placeKey; // once per trial, and again on entering or leaving VR
    stage.placeBar(view.trial.message.scenario);
  }
  if (now - lastDotsAt > DOTS_MS && animates(view)) {
    lastDotsAt = now;
    dots += 1;
    draw();
  }
  stage.renderer.render(stage.scene, stage.camera);
  if (firstFrame) {
    firstFrame = false;
    performance.mark('xvr-first-frame'); // the page weight's time to first frame (test_page.py)
  }
}

// -- the link ---------------------------------------------------------------------------

function restartLink() {
  trialView.dispose();
  save();
  link.stop();
  link.welcome = null;
  link.start();
}

async function enterVR() {
  if (!navigator.xr || stage.renderer.xr.isPresenting) return;
  const session = await navigator.xr.requestSession('immersive-vr', { optionalFeatures: ['local-floor'] });
  session.addEventListener('end', () => {
    logEvent('xr session ended');
    stage.inXR = false;
    stage.applyLook();
    drawPage();
  });
  await stage.renderer.xr.setSession(session);
  stage.inXR = true;
  stage.applyLook(); // the panels stand in the reference space again
  draw();
}

// -- test hooks: read-only views of the app for tests/client/harness.py ----------------

function targets() {
  const list = [];
  if (view.mode === 'xr' && !stage.inXR && !document.getElementById('enter-vr').hidden) list.push({ kind: 'button', id: 'enter-vr', world: null });
  for (const panel of [stage.big, stage.bar]) {
    if (!panel.group.visible) continue;
    panel.group.updateMatrixWorld(true);
    for (const [id, mesh] of panel.hitMeshes) {
      const p = mesh.getWorldPosition(new THREE.Vector3());
      list.push({ kind: 'button', id, world: { x: p.x, y: p.y, z: p.z } });
    }
  }
  const t = view.trial;
  if (t && view.phase === 'ranking' && !t.rankingSent && trialView.scene) {
    stage.root.updateMatrixWorld(true);
    const eye = stage.aimOrigin();
    const probe = new THREE.Raycaster();
    for (const id of t.objectIds) {
      const p = trialView.scene.objectAim(id, eye, probe);
      list.push({ kind: 'object', id, world: { x: p.x, y: p.y, z: p.z } });
    }
  }
  return list;
}

function screenPoint(kind, id) {
  if (kind === 'button' && id === 'enter-vr') {
    const r = document.getElementById('enter-vr').getBoundingClientRect();
    return { x: r.left + r.width / 2, y: r.top + r.height / 2 };
  }
  const target = targets().find((t) => t.kind === kind && t.id === id);
  if (!target || !target.world) return null;
  stage.camera.updateMatrixWorld(true);
  const p = new THREE.Vector3(target.world.x, target.world.y, target.world.z).project(stage.camera);
  const rect = stage.renderer.domElement.getBoundingClientRect();
  return { x: rect.left + ((p.x + 1) / 2) * rect.width, y: rect.top + ((1 - p.y) / 2) * rect.height };
}

window.__xvr = {
  get view() { return view; },
  get phase() { return view?.phase ?? 'connecting'; },
  get mode() { return view?.mode ?? 'desktop'; },
  get inXR() { return stage.inXR; },
  get xrFrames() { return xrFrames; },
  get trial() {
    const t = view?.trial;
    return t ? { trial_id: t.ids.trial_id, attempt: t.ids.attempt, object_ids: t.objectIds.slice() } : null;
  },
  get rankingSoFar() { return view?.trial ? view.trial.ranking.slice() : []; },
  get lastError() { return lastError ?? view?.lastError ?? null; },
  get lastRefusal() { return view?.refusal ?? null; },
  get log() { return log; },
  get link() { return link; },
  get pointing() { return pointing; },
  get barPlacement() { return stage.barPlacement; },
  get highlighted() { return trialView?.scene?.highlighted ?? null; },
  targets: () => targets(),
  pickAt: (x, y) => input.pickAt(x, y),
  screenPoint: (kind, id) => screenPoint(kind, id),
  stats: () => ({ frameWorkMs: frameWork.summary(), pointingMs: pointingWork.summary(), stepRoundTripMs: stepRoundTrip.summary(), rttMs: link ? link.lastRttMs : null }),
};

// -- start ------------------------------------------------------------------------------

function deviceId() {
  const key = 'xvr.client.device_id';
  let id = localStorage.getItem(key);
  if (!id) {
    id = `web-${Math.random().toString(36).slice(2, 10)}`;
    localStorage.setItem(key, id);
  }
  return id;
}

async function decideMode() {
  if (params.get('mode') === 'desktop' || !navigator.xr) return 'desktop';
  try {
    return (await navigator.xr.isSessionSupported('immersive-vr')) ? 'xr' : 'desktop';
  } catch {
    return 'desktop';
  }
}

function savedState() {
  try {
    return JSON.parse(localStorage.getItem(STORE_KEY) ?? 'null');
  } catch {
    return null;
  }
}

async function main() {
  await loadFonts();
  const mode = await decideMode();
  document.body.dataset.mode = mode;
  core = new HeadsetCore({ mode, saved: savedState() });
  trialView = new TrialView(stage.root, [1, 2, 3, 4, 5, 6, 7, 8, 9].map((n) => labelTexture(String(n))), (scenario) => stage.placeObserver(scenario.observer), () => stage.eyeHeight());
  stage.applyLook();
  input = setUpInput(stage, { pick, pickables, press, keyTarget });
  controls = new Controls(document.getElementById('controls'), {
    press: (target) => press(target, performance.now()),
    focus: (target) => showPointed(target),
  });
  document.getElementById('enter-vr').addEventListener('click', () => {
    enterVR().catch((error) => {
      lastError = { code: 'xr', reason: String(error) };
      document.getElementById('status').textContent = `Could not enter VR: ${error}`;
    });
  });
  const scheme = location.protocol === 'https:' ? 'wss:' : 'ws:';
  link = new Link({
    url: `${scheme}//${location.host}/ws/headset`,
    token: TOKEN,
    deviceId: deviceId(),
    mode,
    userAgent: navigator.userAgent,
    sessionId: () => core.sessionId,
    sessionSecret: () => core.outbox.sessionSecret,
    WebSocket,
    now: () => performance.now(),
    setTimeout: (f, ms) => setTimeout(f, ms),
    clearTimeout: (h) => clearTimeout(h),
    setInterval: (f, ms) => setInterval(f, ms),
    clearInterval: (h) => clearInterval(h),
    onMessage: (message) => {
      if (message.type === 'refused') logEvent(`refused ${message.code}: ${message.reason}`);
      apply(core.receive(message, performance.now()));
      save();
    },
    onStatus: ({ status, refusal }) => apply(core.connection(status, refusal, performance.now())),
  });
  apply(core.tick(performance.now()));
  stage.renderer.setAnimationLoop(frame);
  link.start();
}

main();
