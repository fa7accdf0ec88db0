// The participant app: protocol client, trial loop, VR panels, desktop mode, test hooks.
// See docs/participant-client.md. Pure logic lives in sim.js, outbox.js and link.js.
import * as THREE from 'three';
import { Lidar, unicycleStep, wrapAngle } from './sim.js';
import { Outbox, Samples } from './outbox.js';
import { Link, REFUSAL_WORDS } from './link.js';
import { Panel, labelTexture, loadFonts } from './text.js';
import { TrialScene, buildRoom, toThree } from './world.js';
import { showDemographics, showFreeform } from './forms.js';

const params = new URLSearchParams(location.search);
const TOKEN = params.get('token') ?? '';
const STORE_KEY = `xvr.client.outbox.${TOKEN}`;
const EYE_HEIGHT_M = 1.6;

// -- state ------------------------------------------------------------------------------

const hooks = {
  phase: 'connecting',
  mode: 'desktop',
  inXR: false,
  xrFrames: 0,
  trial: null,
  rankingSoFar: [],
  lastError: null,
  lastRefusal: null,
  log: [],
  targets: () => targets(),
  pickAt: (x, y) => pickAt(x, y),
  screenPoint: (kind, id) => screenPoint(kind, id),
  stats: () => ({
    frameWorkMs: frameWork.summary(),
    stepRoundTripMs: stepRoundTrip.summary(),
    rttMs: link ? link.lastRttMs : null,
  }),
};
window.__xvr = hooks;

const frameWork = new Samples(8192);
const stepRoundTrip = new Samples(4096);
let link = null;
let outbox = null;
let welcome = null;
let clockSpeed = 1.0;
let basePhase = 'connecting'; // the session's phase as the last command set it
let linkStatus = 'connecting';
let pauseReason = null;
let ended = null; // 'done' | 'aborted'
let endReason = '';
let trial = null; // the loaded trial, see loadTrial
let questionnaire = null; // {form, index, answers, sent}
let instructionsSent = false;
let pendingForm = null; // {kind: 'demographics' | 'freeform', form}
let formSent = false;
let notice = ''; // a one-line message on the trial bar (e.g. a refused ranking)

// -- three.js ---------------------------------------------------------------------------

const canvasHost = document.getElementById('scene');
const renderer = new THREE.WebGLRenderer({ antialias: true });
renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
renderer.setSize(window.innerWidth, window.innerHeight);
renderer.outputColorSpace = THREE.SRGBColorSpace;
renderer.xr.enabled = true;
renderer.xr.setReferenceSpaceType('local-floor');
canvasHost.append(renderer.domElement);

const scene = new THREE.Scene();
// Desktop view: a 100 degree horizontal field of view, wider than the 90 degrees the
// scenarios place every object and the robot's path in (scenario file observer_fov_deg).
const DESKTOP_HFOV_DEG = 100;
function verticalFov(aspect) {
  return (2 * Math.atan(Math.tan((DESKTOP_HFOV_DEG * Math.PI) / 360) / aspect) * 180) / Math.PI;
}
const camera = new THREE.PerspectiveCamera(verticalFov(window.innerWidth / window.innerHeight), window.innerWidth / window.innerHeight, 0.05, 60);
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
let rankTextures = [];

const raycaster = new THREE.Raycaster();
const scratch = new THREE.Vector3();
const pointer = new THREE.Vector2();

function placeObserver(observer) {
  // world pose of the observer as three: position (x, 0, -y), facing yaw -> rotation yaw - pi/2
  const heading = observer.yaw - Math.PI / 2;
  root.rotation.set(0, -heading, 0);
  toThree(observer.x, observer.y, 0, scratch).applyAxisAngle(THREE.Object3D.DEFAULT_UP, -heading);
  root.position.set(-scratch.x, 0, -scratch.z);
  root.updateMatrixWorld(true);
}

// -- the trial --------------------------------------------------------------------------

function trialKey(m) {
  return `${m.trial_id}#${m.attempt}`;
}

function loadTrial(message) {
  if (trial) trial.scene.dispose();
  const rays = welcome?.lidar_rays ?? 360;
  const range = welcome?.lidar_range_m ?? 6.0;
  const steps = message.drive_steps;
  const path = [];
  for (let i = 0; i <= steps; i += 1) path.push({ x: 0, y: 0, yaw: 0 });
  const start = message.scenario.start;
  Object.assign(path[0], start);
  trial = {
    key: trialKey(message),
    message,
    ids: { trial_id: message.trial_id, attempt: message.attempt },
    objectIds: message.scenario.obstacles.map((o) => o.id),
    scene: new TrialScene(root, message.scenario, rays, range),
    lidar: new Lidar(message.scenario.obstacles, rays, range),
    distances: new Float64Array(rays),
    hits: new Int32Array(rays),
    viewDistances: new Float64Array(rays),
    viewHits: new Int32Array(rays),
    viewPose: { x: start.x, y: start.y, yaw: start.yaw },
    path,
    steps,
    dt: 1 / message.policy_hz,
    holdS: message.hold_s,
    sub: 'trial_ready',
    known: 0, // path[0..known] is known
    sentStep: -1, // the last state step sent: the robot moves from path[sentStep] on
    sentAt: 0, // when it was sent (ms): the motion to path[sentStep + 1] takes segMs
    segMs: (1000 / message.policy_hz) / clockSpeed,
    stateTimer: null,
    haltAt: 0,
    aPressAt: null,
    halted: false,
    holdEndsAt: 0,
    importance: null,
    importanceDirty: true,
    ranking: [],
    revisions: 0,
    rankingOpenedAt: 0,
    rankingSent: false,
  };
  placeObserver(message.scenario.observer);
  trial.scene.setRobotPose(path[0]);
  trial.scene.setImportance(null);
  hooks.rankingSoFar = [];
  notice = '';
}

function onTrial(message) {
  if (!trial || trial.key !== trialKey(message)) loadTrial(message);
  basePhase = trial.sub;
  hooks.trial = { trial_id: message.trial_id, attempt: message.attempt, object_ids: trial.objectIds.slice() };
}

function pressA() {
  if (hooks.phase === 'instructions') return finishInstructions();
  if (hooks.phase !== 'trial_ready' || !trial) return;
  if (outbox.pending('a_press', trial.ids)) return;
  trial.aPressAt = performance.now();
  link.sendEvent({ type: 'a_press', ...trial.ids });
  notice = 'Starting\u2026';
  refreshPanels();
}

function onDrive(message) {
  if (!trial || trial.key !== trialKey(message)) return;
  const step = message.next_step;
  trial.sub = 'driving';
  basePhase = 'driving';
  notice = '';
  if (trial.aPressAt === null) trial.aPressAt = performance.now() - (step * trial.dt * 1000) / clockSpeed;
  if (outbox.pending('state', { ...trial.ids, step })) return; // resent by the link already
  Object.assign(trial.path[step], message.pose);
  for (let i = 0; i < step; i += 1) Object.assign(trial.path[i], message.pose);
  trial.known = step;
  trial.halted = false;
  trial.segMs = (1000 * trial.dt) / clockSpeed;
  trial.scene.stop.visible = false;
  sendState(step);
  refreshPanels();
}

function sendState(step) {
  const pose = trial.path[step];
  trial.lidar.cast(pose, trial.distances, trial.hits);
  const distances = new Array(trial.distances.length);
  const hitIds = new Array(trial.hits.length);
  for (let i = 0; i < distances.length; i += 1) {
    distances[i] = Math.round(trial.distances[i] * 1e6) / 1e6;
    hitIds[i] = trial.hits[i] >= 0 ? trial.lidar.ids[trial.hits[i]] : null;
  }
  const scenarioGoal = trial.message.scenario.goal;
  trial.sentStep = step;
  trial.sentAt = performance.now();
  link.sendEvent({
    type: 'state',
    ...trial.ids,
    step,
    t: Math.round(Math.max(0, performance.now() - trial.aPressAt)) / 1000,
    pose: { x: pose.x, y: pose.y, yaw: pose.yaw },
    goal: { x: scenarioGoal.x, y: scenarioGoal.y },
    distances,
    hit_ids: hitIds,
  });
}

function onStep(message) {
  if (!trial || trial.key !== trialKey(message)) return;
  const k = message.step;
  if (k !== trial.known || k >= trial.steps) return; // the reply to a resent state
  if (k === trial.sentStep) stepRoundTrip.add(performance.now() - trial.sentAt);
  unicycleStep(trial.path[k], message.velocity.v, message.velocity.omega, trial.dt, trial.path[k + 1]);
  trial.known = k + 1;
  if (trial.message.visualisation.xai && message.importance) {
    trial.importance = message.importance;
    trial.importanceDirty = true;
  }
  if (k + 1 < trial.steps) {
    // The next state is due once the robot has driven to the pose it is sensed at: one
    // policy step of robot time (dt / clock_speed real seconds) after the last state, or
    // now if the round trip took longer. Timers, not frames, so slow frames cannot stretch it.
    const current = trial;
    const due = trial.sentAt + trial.segMs - performance.now();
    clearTimeout(trial.stateTimer);
    trial.stateTimer = setTimeout(() => {
      if (trial === current && current.known === k + 1 && current.sentStep === k && hooks.phase !== 'paused') sendState(k + 1);
    }, Math.max(0, due));
  }
}

function onHalt(message) {
  if (!trial || trial.key !== trialKey(message)) return;
  if (trial.sub === 'hold' || trial.sub === 'ranking') {
    basePhase = trial.sub;
    return;
  }
  trial.halted = true;
  trial.holdS = message.hold_s;
  if (trial.known < trial.steps) {
    // e.g. a reload after the drive: stand where the server says the robot stopped
    Object.assign(trial.path[trial.steps], message.pose);
    for (let i = trial.known; i < trial.steps; i += 1) Object.assign(trial.path[i], message.pose);
    trial.known = trial.steps;
    trial.sentStep = trial.steps - 1;
    trial.sentAt = performance.now() - trial.segMs;
  }
  trial.haltAt = performance.now();
  trial.sub = 'driving';
  basePhase = 'driving';
}

function openRanking() {
  trial.sub = 'ranking';
  basePhase = 'ranking';
  trial.rankingOpenedAt = performance.now();
  trial.scene.rayLines.visible = false;
  trial.scene.setImportance(null);
  trial.scene.stop.visible = false;
  refreshPanels();
}

function rankObject(id) {
  if (hooks.phase !== 'ranking' || !trial || trial.rankingSent) return;
  if (!trial.objectIds.includes(id) || trial.ranking.includes(id)) return;
  trial.ranking.push(id);
  hooks.rankingSoFar = trial.ranking.slice();
  trial.scene.setRanking(trial.ranking, rankTextures);
  refreshPanels();
}

function resetRanking() {
  if (hooks.phase !== 'ranking' || !trial || trial.rankingSent || trial.ranking.length === 0) return;
  trial.ranking = [];
  trial.revisions += 1;
  hooks.rankingSoFar = [];
  trial.scene.setRanking([], rankTextures);
  refreshPanels();
}

function confirmRanking() {
  if (hooks.phase !== 'ranking' || !trial || trial.rankingSent) return;
  if (trial.ranking.length !== trial.objectIds.length) return;
  trial.rankingSent = true;
  sendRanking();
  notice = 'Ranking sent.';
  refreshPanels();
}

function sendRanking() {
  const responseTime = Math.max(0, (performance.now() - trial.rankingOpenedAt) / 1000);
  trial.rankingEvent = link.sendEvent({
    type: 'ranking',
    ...trial.ids,
    ranking: trial.ranking.slice(),
    revisions: trial.revisions,
    response_time_s: Math.round(responseTime * 1000) / 1000,
  });
}

// -- forms and panels -------------------------------------------------------------------

function finishInstructions() {
  if (instructionsSent || outbox.pending('instructions_done')) return;
  instructionsSent = true;
  link.sendEvent({ type: 'instructions_done' });
  refreshPanels();
}

function onQuestionnaireForm(message) {
  if (!questionnaire || questionnaire.form.block !== message.block) {
    questionnaire = { form: message, index: 0, answers: {}, sent: false };
  }
  basePhase = 'questionnaire';
}

function answerLikert(itemId, value) {
  if (hooks.phase !== 'questionnaire' || !questionnaire || questionnaire.sent) return;
  const items = questionnaire.form.items;
  const item = items[questionnaire.index];
  if (!item || item.id !== itemId) return;
  questionnaire.answers[itemId] = value;
  questionnaire.index += 1;
  if (questionnaire.index >= items.length) {
    questionnaire.sent = true;
    const answers = {};
    for (const it of items) answers[it.id] = questionnaire.answers[it.id];
    link.sendEvent({ type: 'questionnaire', block: questionnaire.form.block, answers });
  }
  refreshPanels();
}

function likertBack() {
  if (hooks.phase !== 'questionnaire' || !questionnaire || questionnaire.sent || questionnaire.index === 0) return;
  questionnaire.index -= 1;
  refreshPanels();
}

function onForm(kind, message) {
  basePhase = kind;
  if (pendingForm && pendingForm.kind === kind && (formSent || document.getElementById('form-host').childElementCount)) {
    refreshPage();
    return;
  }
  pendingForm = { kind, form: message };
  formSent = outbox.pending(kind);
  const host = document.getElementById('form-host');
  const submit = (answers) => {
    if (formSent) return;
    formSent = true;
    link.sendEvent({ type: kind, answers });
    refreshPage();
  };
  if (kind === 'demographics') showDemographics(host, message, submit);
  else showFreeform(host, message, submit);
  // Typing needs the 2-D page: leave VR (the participant enters again after the form).
  const session = renderer.xr.getSession();
  if (session) session.end();
}

const PHASE_TEXT = {
  connecting: ['Connecting', 'Connecting to the study server\u2026'],
  reconnecting: ['Reconnecting', 'The connection to the study server was lost. Reconnecting by itself; please wait.'],
  waiting: ['Please wait', 'Waiting for the experimenter to start the session.'],
};

function refreshPanels() {
  const phase = hooks.phase;
  const W = big.canvas.width;
  const H = big.canvas.height;
  let bigSpec = null;
  let barSpec = null;
  const sceneVisible = trial && ['trial_ready', 'driving', 'hold', 'ranking', 'reconnecting', 'paused'].includes(phase);
  if (trial) trial.scene.group.visible = Boolean(sceneVisible);
  if (phase in PHASE_TEXT) {
    const [title, body] = PHASE_TEXT[phase];
    bigSpec = { kicker: 'xvr study', title, body: body + (linkStatus === 'reconnecting' ? '' : ''), footer: liveDots() };
    if (phase === 'reconnecting' && trial && sceneVisible) {
      barSpec = { title: 'Reconnecting\u2026', titleSize: 44, body: 'The study continues by itself.', bodySize: 28 };
      bigSpec = null;
    }
  } else if (phase === 'refused') {
    const r = hooks.lastRefusal ?? {};
    bigSpec = { kicker: `refused: ${r.code ?? ''}`, kickerColor: '#f87171', title: 'The server did not accept this headset', body: `${REFUSAL_WORDS[r.code] ?? ''}\n\nServer: ${r.reason ?? ''}`, bodySize: 30, footer: r.code === 'device_busy' ? `Trying again every 2 s ${liveDots()}` : 'Reload the page once the cause is fixed.' };
  } else if (phase === 'paused') {
    const consent = pauseReason?.reason_code === 'consent';
    bigSpec = consent
      ? { kicker: 'Welcome', title: 'Please wait for the experimenter', body: 'The experimenter will confirm your consent, then the study begins.', footer: liveDots() }
      : { kicker: 'Paused', title: 'The study is paused', body: pauseReason?.reason ? `Reason: ${pauseReason.reason}` : 'The experimenter paused the session.', footer: liveDots() };
  } else if (phase === 'instructions') {
    bigSpec = {
      kicker: 'Instructions',
      title: 'Rank what mattered to the robot',
      body:
        'A robot drives towards the green ring for 3 seconds, then stops. ' +
        'Afterwards, point at the five objects in order of how much each influenced the robot\u2019s path, most important first. ' +
        'Numbers 1-5 appear on them. Press B or Y to start again, then confirm.\n' +
        `You begin with ${welcomeTraining()} training trials.`,
      bodySize: 30,
      buttons: instructionsSent ? [] : [{ id: 'next', label: 'Continue (A)', x: W - 48 - 360, y: H - 48 - 96, w: 360, h: 96, style: 'primary' }],
      footer: instructionsSent ? 'Loading the first trial\u2026' : null,
    };
  } else if (phase === 'trial_ready' && trial) {
    const m = trial.message;
    const label = m.phase === 'training' ? `Training ${m.trial_index}` : `Block ${m.block} \u00b7 trial ${m.trial_in_block}`;
    barSpec = {
      kicker: label,
      title: notice || 'Press A to start the robot',
      titleSize: 40,
      buttons: notice ? [] : [{ id: 'start', label: 'Start (A)', x: bar.canvas.width - 40 - 260, y: bar.canvas.height - 40 - 88, w: 260, h: 88, style: 'primary' }],
    };
  } else if (phase === 'ranking' && trial) {
    const n = trial.ranking.length;
    const total = trial.objectIds.length;
    const buttons = [];
    const BW = bar.canvas.width;
    if (!trial.rankingSent) {
      const BY = bar.canvas.height - 40 - 88;
      if (n > 0) buttons.push({ id: 'reset', label: 'Reset (B)', x: BW - 40 - 230 - 20 - 260, y: BY, w: 230, h: 88 });
      if (n === total) buttons.push({ id: 'confirm', label: 'Confirm (Enter)', x: BW - 40 - 260, y: BY, w: 260, h: 88, size: 32, style: 'primary' });
    }
    barSpec = {
      kicker: 'Ranking',
      title: trial.rankingSent ? notice || 'Ranking sent.' : n === total ? 'All ranked. Confirm or reset.' : `Point at the object ranked ${n + 1} of ${total}`,
      titleSize: 36,
      footer: trial.rankingSent ? '' : notice,
      buttons,
    };
  } else if (phase === 'questionnaire' && questionnaire) {
    bigSpec = likertSpec();
  } else if (phase === 'demographics' || phase === 'freeform') {
    bigSpec = { kicker: 'Please take off the headset', title: 'A short form on the screen', body: 'The next questions need typing. They are on the page in the browser; afterwards, enter VR again.' };
  } else if (phase === 'done') {
    bigSpec = { kicker: 'Finished', title: 'Thank you!', body: 'The study is complete. Please take off the headset.', buttons: [{ id: 'next', label: 'Next participant', x: W - 48 - 400, y: H - 48 - 96, w: 400, h: 96 }] };
  } else if (phase === 'aborted') {
    bigSpec = { kicker: 'Ended', title: 'The session was ended', body: endReason ? `Reason: ${endReason}` : 'The experimenter ended the session.', buttons: [{ id: 'next', label: 'Next participant', x: W - 48 - 400, y: H - 48 - 96, w: 400, h: 96 }] };
  }
  big.group.visible = Boolean(bigSpec);
  bar.group.visible = Boolean(barSpec);
  if (bigSpec) big.draw(bigSpec);
  if (barSpec) bar.draw(barSpec);
  refreshPage();
}

function welcomeTraining() {
  return lastInstructions?.training_trials ?? 2;
}
let lastInstructions = null;

function likertSpec() {
  const { form, index, sent } = questionnaire;
  const items = form.items;
  const W = big.canvas.width;
  const H = big.canvas.height;
  if (sent || index >= items.length) {
    return { kicker: `Questionnaire \u00b7 block ${form.block}`, title: 'Thank you', body: 'Your answers are sent.', footer: liveDots() };
  }
  const item = items[index];
  const labels = new Map((form.scale.labels ?? []).map((l) => [l.value, l.text]));
  const buttons = [];
  const count = form.scale.max - form.scale.min + 1;
  const gap = 12;
  const bw = (W - 96 - gap * (count - 1)) / count;
  for (let v = form.scale.min; v <= form.scale.max; v += 1) {
    const i = v - form.scale.min;
    const chosen = questionnaire.answers[item.id] === v;
    buttons.push({ id: `likert-${item.id}-${v}`, label: String(v), sub: labels.get(v) ?? '', x: 48 + i * (bw + gap), y: H - 48 - 96 - 40 - 150, w: bw, h: 150, size: 52, style: chosen ? 'selected' : undefined });
  }
  if (index > 0) buttons.push({ id: 'back', label: 'Back', x: 48, y: H - 48 - 80, w: 200, h: 80, size: 32 });
  return {
    kicker: `Questionnaire \u00b7 block ${form.block} \u00b7 ${index + 1} of ${items.length}`,
    title: item.text,
    titleSize: 46,
    buttons,
  };
}

let dotsPhase = 0;
function liveDots() {
  return ['\u25cf \u25cb \u25cb', '\u25cb \u25cf \u25cb', '\u25cb \u25cb \u25cf'][dotsPhase % 3];
}

// The 2-D page: status and Enter VR (xr mode), forms (both modes).
function refreshPage() {
  const page = document.getElementById('page');
  const status = document.getElementById('status');
  const enter = document.getElementById('enter-vr');
  const formHost = document.getElementById('form-host');
  const phase = hooks.phase;
  const inForm = (phase === 'demographics' || phase === 'freeform') && !formSent;
  formHost.hidden = !inForm;
  const showEnter = hooks.mode === 'xr' && !hooks.inXR && !inForm;
  enter.hidden = !showEnter;
  const statusText = pageStatus(phase);
  status.textContent = statusText;
  status.hidden = inForm || (!showEnter && hooks.mode === 'desktop' && !(phase === 'demographics' || phase === 'freeform'));
  page.hidden = !(inForm || showEnter || ((phase === 'demographics' || phase === 'freeform') && formSent));
  document.body.dataset.phase = phase;
}

function pageStatus(phase) {
  if (phase === 'refused') return `Refused (${hooks.lastRefusal?.code}): ${REFUSAL_WORDS[hooks.lastRefusal?.code] ?? hooks.lastRefusal?.reason ?? ''}`;
  if (phase === 'demographics' || phase === 'freeform') return formSent ? 'Thank you. Put the headset on again and press Enter VR.' : '';
  return {
    connecting: 'Connecting to the study server\u2026',
    reconnecting: 'Reconnecting to the study server\u2026',
    waiting: 'Waiting for the experimenter to start the session.',
    paused: pauseReason?.reason_code === 'consent' ? 'Waiting for the experimenter to confirm consent.' : `Paused: ${pauseReason?.reason ?? ''}`,
    done: 'The study is complete. Thank you!',
    aborted: `The session was ended. ${endReason}`,
  }[phase] ?? 'Put on the headset and press Enter VR.';
}

// -- server messages --------------------------------------------------------------------

const OUTSIDE_TRIALS = new Set(['demographics_form', 'instructions', 'questionnaire_form', 'freeform_form', 'done', 'aborted']);

function onMessage(message) {
  if (OUTSIDE_TRIALS.has(message.type)) {
    hooks.trial = null; // the contract: a trial only while one is shown
    hooks.rankingSoFar = [];
  }
  switch (message.type) {
    case 'welcome':
      welcome = message;
      clockSpeed = Number(message.clock_speed) > 0 ? Number(message.clock_speed) : 1.0;
      if (!message.resumed) {
        // a new session (or a restarted server): local progress of the old one is void
        if (trial && !message.resumed) trial.sub = 'trial_ready';
        instructionsSent = false;
        questionnaire = null;
        formSent = false;
        pendingForm = null;
      }
      ended = null;
      saveOutbox();
      break;
    case 'refused':
      hooks.lastRefusal = message;
      logEvent(`refused ${message.code}: ${message.reason}`);
      break;
    case 'paused':
      pauseReason = message;
      basePhase = 'paused';
      break;
    case 'demographics_form':
      onForm('demographics', message);
      break;
    case 'freeform_form':
      onForm('freeform', message);
      break;
    case 'instructions':
      lastInstructions = message;
      basePhase = 'instructions';
      if (!outbox.pending('instructions_done')) instructionsSent = false;
      break;
    case 'trial':
      onTrial(message);
      break;
    case 'drive':
      onDrive(message);
      break;
    case 'step':
      onStep(message);
      break;
    case 'halt':
      onHalt(message);
      break;
    case 'questionnaire_form':
      onQuestionnaireForm(message);
      break;
    case 'done':
    case 'aborted':
      ended = message.type;
      endReason = message.reason ?? '';
      basePhase = message.type;
      outbox.reset(); // the next participant starts with session_id null
      break;
    case 'error':
      onError(message);
      break;
    default:
      break;
  }
  saveOutbox();
  updatePhase();
}

function onError(message) {
  hooks.lastError = message;
  logEvent(`error ${message.code}: ${message.reason}`);
  if (!trial) return;
  const event = trial.rankingEvent;
  if (event && message.reply_to === event.seq) {
    if (message.code === 'too_early') {
      // The hold is measured from the server's halt: send a new ranking once it is over.
      const waitMs = (1000 * (trial.holdS ?? 1)) / clockSpeed;
      const current = trial;
      setTimeout(() => {
        if (trial === current && trial.rankingSent) sendRanking();
      }, waitMs);
    } else if (message.code !== 'seq_conflict') {
      trial.rankingSent = false;
      notice = `Not accepted: ${message.reason}`;
    }
  }
}

function onStatus({ status, refusal }) {
  linkStatus = status;
  if (refusal) hooks.lastRefusal = refusal;
  updatePhase();
}

function updatePhase() {
  let phase;
  if (ended && linkStatus !== 'connected') phase = ended;
  else if (linkStatus === 'refused' || linkStatus === 'busy') phase = 'refused';
  else if (linkStatus === 'waiting') phase = 'waiting';
  else if (linkStatus === 'reconnecting') phase = 'reconnecting';
  else if (linkStatus === 'connecting' || !welcome) phase = 'connecting';
  else phase = basePhase;
  if (hooks.phase !== phase) {
    hooks.phase = phase;
    logEvent(`phase ${phase}`);
  }
  refreshPanels();
}

function logEvent(text) {
  hooks.log.push(`${(performance.now() / 1000).toFixed(3)} ${text}`);
  if (hooks.log.length > 200) hooks.log.shift();
}

function saveOutbox() {
  try {
    localStorage.setItem(STORE_KEY, JSON.stringify(outbox));
  } catch {
    /* private mode or full: the session still runs, a reload starts a new connection */
  }
}

// -- the frame loop ---------------------------------------------------------------------

let lastDotsAt = 0;

function lerpPose(a, b, f, out) {
  out.x = a.x + (b.x - a.x) * f;
  out.y = a.y + (b.y - a.y) * f;
  out.yaw = a.yaw + wrapAngle(b.yaw - a.yaw) * f;
  return out;
}

function advanceTrial(now) {
  const t = trial;
  const k = t.sentStep;
  if (k < 0) return;
  if (t.known > k) {
    const f = Math.min(1, Math.max(0, (now - t.sentAt) / t.segMs));
    lerpPose(t.path[k], t.path[k + 1], f, t.viewPose);
  } else {
    const p = t.path[k];
    t.viewPose.x = p.x;
    t.viewPose.y = p.y;
    t.viewPose.yaw = p.yaw;
  }
  t.scene.setRobotPose(t.viewPose);
  const arrived = t.known >= t.steps && now >= t.sentAt + t.segMs;
  if (t.halted && t.sub === 'driving' && arrived) {
    t.sub = 'hold';
    basePhase = 'hold';
    t.scene.stop.visible = true;
    t.holdEndsAt = Math.max(t.sentAt + t.segMs, t.haltAt) + (1000 * t.holdS) / clockSpeed;
    updatePhase();
  }
  if (t.sub === 'hold' && now >= t.holdEndsAt) {
    openRanking();
    updatePhase();
  }
  const showViz = t.sub === 'driving' || t.sub === 'hold';
  if (t.message.visualisation.lidar) {
    t.scene.rayLines.visible = showViz;
    if (showViz) {
      t.lidar.cast(t.viewPose, t.viewDistances, t.viewHits);
      t.scene.updateRays(t.viewPose, t.viewDistances, t.viewHits);
    }
  }
  if (t.importanceDirty && showViz) {
    t.importanceDirty = false;
    t.scene.setImportance(t.message.visualisation.xai ? t.importance : null);
  }
}

// One frame; an exception is logged and the loop goes on (three's loop would stop at it,
// freezing the participant's view).
function frame(time, xrFrame) {
  try {
    drawFrame(xrFrame);
  } catch (error) {
    hooks.lastError = { code: 'frame', reason: String(error?.stack ?? error) };
    logEvent(`frame error: ${error}`);
  }
}

function drawFrame(xrFrame) {
  const now = performance.now();
  if (xrFrame) hooks.xrFrames += 1;
  if (trial && (trial.sub === 'driving' || trial.sub === 'hold') && hooks.phase !== 'paused') {
    const start = performance.now();
    advanceTrial(now);
    frameWork.add(performance.now() - start);
  }
  if (xrFrame) pollControllers();
  if (now - lastDotsAt > 600 && (big.group.visible || bar.group.visible) && !['questionnaire', 'instructions', 'ranking', 'trial_ready', 'done', 'aborted'].includes(hooks.phase)) {
    lastDotsAt = now;
    dotsPhase += 1;
    refreshPanels();
  }
  renderer.render(scene, camera);
}

// -- pointing and pressing --------------------------------------------------------------

function pickables() {
  const list = [];
  for (const panel of [big, bar]) if (panel.group.visible) for (const mesh of panel.hitMeshes.values()) list.push(mesh);
  if (trial && hooks.phase === 'ranking') list.push(...trial.scene.pickables());
  return list;
}

function pick() {
  const hits = raycaster.intersectObjects(pickables(), false);
  return hits.length ? hits[0].object.userData : null;
}

function activate(target) {
  if (!target) return;
  if (target.kind === 'object') return rankObject(target.id);
  const id = target.id;
  if (id === 'next') {
    if (hooks.phase === 'instructions') finishInstructions();
    else if (hooks.phase === 'done' || hooks.phase === 'aborted') nextParticipant();
  } else if (id === 'start') pressA();
  else if (id === 'reset') resetRanking();
  else if (id === 'confirm') confirmRanking();
  else if (id === 'back') likertBack();
  else if (id.startsWith('likert-')) {
    const parts = id.split('-');
    answerLikert(parts.slice(1, -1).join('-'), Number(parts[parts.length - 1]));
  }
}

function nextParticipant() {
  ended = null;
  trial?.scene.dispose();
  trial = null;
  hooks.trial = null;
  basePhase = 'connecting';
  welcome = null;
  outbox.reset();
  saveOutbox();
  link.stop();
  link.welcome = null;
  link.start();
}

const controllers = [];
function setUpControllers() {
  for (let i = 0; i < 2; i += 1) {
    const controller = renderer.xr.getController(i);
    const ray = new THREE.Line(
      new THREE.BufferGeometry().setFromPoints([new THREE.Vector3(0, 0, 0), new THREE.Vector3(0, 0, -4)]),
      new THREE.LineBasicMaterial({ color: 0x93c5fd }),
    );
    controller.add(ray);
    const handle = new THREE.Mesh(new THREE.CylinderGeometry(0.018, 0.024, 0.12, 16), new THREE.MeshStandardMaterial({ color: 0x374151 }));
    handle.rotation.x = Math.PI / 2;
    handle.position.z = 0.05;
    controller.add(handle);
    const entry = { controller, source: null, pressed: [false, false, false, false, false, false] };
    controller.addEventListener('connected', (event) => {
      entry.source = event.data;
    });
    controller.addEventListener('disconnected', () => {
      entry.source = null;
    });
    // iwer fires select before selectstart; selectstart is the press itself
    controller.addEventListener('selectstart', () => {
      controller.updateMatrixWorld(true);
      raycaster.setFromXRController(controller);
      activate(pick());
    });
    scene.add(controller);
    controllers.push(entry);
  }
}

function pollControllers() {
  for (const entry of controllers) {
    const gamepad = entry.source?.gamepad;
    if (!gamepad) continue;
    for (const index of [4, 5]) {
      const down = Boolean(gamepad.buttons[index]?.pressed);
      if (down && !entry.pressed[index]) {
        if (index === 4) pressA(); // A (right) or X (left)
        else resetRanking(); // B (right) or Y (left)
      }
      entry.pressed[index] = down;
    }
  }
}

async function enterVR() {
  if (!navigator.xr || renderer.xr.isPresenting) return;
  const session = await navigator.xr.requestSession('immersive-vr', { optionalFeatures: ['local-floor'] });
  session.addEventListener('end', () => {
    logEvent('xr session ended');
    hooks.inXR = false;
    applyLook();
    refreshPage();
  });
  await renderer.xr.setSession(session);
  hooks.inXR = true;
  applyLook(); // the panels stand in the reference space again
  refreshPanels();
}

// desktop: drag to look around, click to point
let drag = null;
const look = { yaw: 0, pitch: -0.12 };
function applyLook() {
  camera.rotation.set(look.pitch, look.yaw, 0);
  // Desktop: the panels turn with the view (a screen has no lectern to look past), so an
  // object behind the trial bar comes out from under it when the participant looks aside.
  hud.rotation.y = hooks.inXR ? 0 : look.yaw;
  hud.updateMatrixWorld(true);
}
function setUpDesktop() {
  const el = renderer.domElement;
  el.addEventListener('pointerdown', (e) => {
    drag = { x: e.clientX, y: e.clientY, moved: false, yaw: look.yaw, pitch: look.pitch };
    el.setPointerCapture(e.pointerId);
  });
  el.addEventListener('pointermove', (e) => {
    if (!drag) {
      hoverAt(e.clientX, e.clientY);
      return;
    }
    const dx = e.clientX - drag.x;
    const dy = e.clientY - drag.y;
    if (Math.abs(dx) + Math.abs(dy) > 5) drag.moved = true;
    if (drag.moved) {
      look.yaw = drag.yaw + dx * 0.004;
      look.pitch = Math.max(-1.2, Math.min(1.2, drag.pitch + dy * 0.004));
      applyLook();
    }
  });
  el.addEventListener('pointerup', (e) => {
    if (drag && !drag.moved) clickAt(e.clientX, e.clientY);
    drag = null;
  });
  window.addEventListener('keydown', (e) => {
    if (e.target instanceof HTMLInputElement || e.target instanceof HTMLTextAreaElement || e.target instanceof HTMLSelectElement) return;
    if (e.key === ' ' || e.key === 'a' || e.key === 'A') {
      e.preventDefault();
      pressA();
    } else if (e.key === 'Backspace' || e.key === 'r' || e.key === 'R') {
      e.preventDefault();
      resetRanking();
    } else if (e.key === 'Enter') {
      if (hooks.phase === 'ranking') confirmRanking();
      else if (hooks.phase === 'instructions') finishInstructions();
    } else if (/^[1-9]$/.test(e.key) && hooks.phase === 'questionnaire' && questionnaire && !questionnaire.sent) {
      const item = questionnaire.form.items[questionnaire.index];
      const v = Number(e.key);
      if (item && v >= questionnaire.form.scale.min && v <= questionnaire.form.scale.max) answerLikert(item.id, v);
    }
  });
  window.addEventListener('resize', () => {
    camera.aspect = window.innerWidth / window.innerHeight;
    camera.fov = verticalFov(camera.aspect);
    camera.updateProjectionMatrix();
    renderer.setSize(window.innerWidth, window.innerHeight);
  });
}

function setPointer(clientX, clientY) {
  const rect = renderer.domElement.getBoundingClientRect();
  pointer.set(((clientX - rect.left) / rect.width) * 2 - 1, -((clientY - rect.top) / rect.height) * 2 + 1);
  camera.updateMatrixWorld(true);
  raycaster.setFromCamera(pointer, camera);
}

function clickAt(x, y) {
  activate(pickAt(x, y));
}

/** What a click at (x, y) CSS pixels would point at: {kind, id} or null. */
function pickAt(x, y) {
  setPointer(x, y);
  return pick();
}

function hoverAt(x, y) {
  const target = pickAt(x, y);
  const id = target?.kind === 'button' ? target.id : null;
  big.setHover(big.hitMeshes.has(id) ? id : null);
  bar.setHover(bar.hitMeshes.has(id) ? id : null);
  renderer.domElement.style.cursor = target ? 'pointer' : 'grab';
}

// -- test hooks -------------------------------------------------------------------------

function targets() {
  const list = [];
  if (hooks.mode === 'xr' && !hooks.inXR && !document.getElementById('enter-vr').hidden) {
    list.push({ kind: 'button', id: 'enter-vr', world: null });
  }
  for (const panel of [big, bar]) {
    if (!panel.group.visible) continue;
    panel.group.updateMatrixWorld(true);
    for (const [id, mesh] of panel.hitMeshes) {
      const p = mesh.getWorldPosition(new THREE.Vector3());
      list.push({ kind: 'button', id, world: { x: p.x, y: p.y, z: p.z } });
    }
  }
  if (trial && hooks.phase === 'ranking' && !trial.rankingSent) {
    root.updateMatrixWorld(true);
    const eye = aimOrigin();
    const probe = new THREE.Raycaster();
    for (const id of trial.objectIds) {
      const p = trial.scene.objectAim(id, eye, probe);
      list.push({ kind: 'object', id, world: { x: p.x, y: p.y, z: p.z } });
    }
  }
  return list;
}

/** Where the participant points from: the head (camera) in three world coordinates. */
function aimOrigin() {
  const xrCamera = renderer.xr.isPresenting ? renderer.xr.getCamera() : camera;
  xrCamera.updateMatrixWorld(true);
  return new THREE.Vector3().setFromMatrixPosition(xrCamera.matrixWorld);
}

function screenPoint(kind, id) {
  if (kind === 'button' && id === 'enter-vr') {
    const r = document.getElementById('enter-vr').getBoundingClientRect();
    return { x: r.left + r.width / 2, y: r.top + r.height / 2 };
  }
  const target = targets().find((t) => t.kind === kind && t.id === id);
  if (!target || !target.world) return null;
  camera.updateMatrixWorld(true);
  const p = new THREE.Vector3(target.world.x, target.world.y, target.world.z).project(camera);
  const rect = renderer.domElement.getBoundingClientRect();
  return { x: rect.left + ((p.x + 1) / 2) * rect.width, y: rect.top + ((1 - p.y) / 2) * rect.height };
}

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
  if (params.get('mode') === 'desktop') return 'desktop';
  if (!navigator.xr) return 'desktop';
  try {
    return (await navigator.xr.isSessionSupported('immersive-vr')) ? 'xr' : 'desktop';
  } catch {
    return 'desktop';
  }
}

async function main() {
  await loadFonts();
  rankTextures = [1, 2, 3, 4, 5, 6, 7, 8, 9].map((n) => labelTexture(String(n)));
  hooks.mode = await decideMode();
  document.body.dataset.mode = hooks.mode;
  applyLook();
  setUpDesktop();
  setUpControllers();
  document.getElementById('enter-vr').addEventListener('click', () => {
    enterVR().catch((error) => {
      hooks.lastError = { code: 'xr', reason: String(error) };
      document.getElementById('status').textContent = `Could not enter VR: ${error}`;
    });
  });
  let saved;
  try {
    saved = JSON.parse(localStorage.getItem(STORE_KEY) ?? 'null');
  } catch {
    saved = null;
  }
  outbox = new Outbox(saved);
  const scheme = location.protocol === 'https:' ? 'wss:' : 'ws:';
  link = new Link({
    url: `${scheme}//${location.host}/ws/headset`,
    token: TOKEN,
    deviceId: deviceId(),
    mode: hooks.mode,
    userAgent: navigator.userAgent,
    outbox,
    WebSocket,
    now: () => performance.now(),
    setTimeout: (f, ms) => setTimeout(f, ms),
    clearTimeout: (h) => clearTimeout(h),
    setInterval: (f, ms) => setInterval(f, ms),
    clearInterval: (h) => clearInterval(h),
    onMessage,
    onStatus,
    onSent: () => saveOutbox(),
  });
  hooks.link = link;
  renderer.setAnimationLoop(frame);
  refreshPanels();
  link.start();
}

main();
