// The experimenter console: folds the server's events into one state and renders it.
// Frames in and out are the console wire format, one JSON Schema per kind in
// protocols/schemas/console/ (docs/console.md): the snapshot, the hub's events, the replies;
// out: {"kind": "control", ...} and, before a session, {"kind": "setup", ...}.
"use strict";

(() => {
  const UNAUTHORIZED = 4401;
  const MAX_LOG = 20000; // as the server side keeps (study.console.view.MAX_LOG_ENTRIES)
  const TRIAL_PHASES = new Set(["training", "trial"]);
  const FINAL_PHASES = new Set(["done", "aborted"]);

  const state = {
    connected: false,
    session: null,
    headset: { connected: false },
    phase: { phase: "setup" },
    paused: false,
    trial: null,
    path: [],
    step: null,
    frame: null,
    rankings: new Map(),
    trialConditions: new Map(),
    blockTimes: new Map(),
    firstT: null,
    lastT: null,
    endT: null,
    lastRanking: null,
    questionnaire: [],
    forms: {},
    log: [],
    progress: null, // trial x of N, elapsed, expected end (study.console.view.SessionPace)
    lobby: null, // the Before-the-session card of a server started without --participant
    proposal: null,
    server: null,
    waitingHeadset: null,
    controls: null, // the server's control vocabulary (study.server.controls), from the snapshot
  };
  window.consoleState = state; // read-only view for debugging from the browser's devtools

  const $ = (id) => document.getElementById(id);
  const params = new URLSearchParams(location.search);
  let token = params.get("token");
  let followed = params.get("participant");
  let proposeTimer = null;
  let socket = null;
  let requestCounter = 0;
  let reconnectDelay = 500;
  let drawPending = false;
  let logShown = 0; // entries of state.log already in the page's list

  // ---------- formatting ----------
  const fmt = (value, digits = 2) => (value == null || !Number.isFinite(Number(value)) ? "–" : Number(value).toFixed(digits));
  const clock = (t) => (t == null ? "–" : new Date(t * 1000).toLocaleTimeString([], { hour12: false }));
  const duration = (s) => {
    if (s == null || !Number.isFinite(s)) return "–";
    const m = Math.floor(s / 60);
    return m > 0 ? `${m} min ${Math.round(s - 60 * m)} s` : `${s.toFixed(1)} s`;
  };
  function el(tag, attrs = {}, ...children) {
    const node = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs)) {
      if (k === "class") node.className = v; else node.setAttribute(k, v);
    }
    for (const child of children) node.append(child instanceof Node ? child : document.createTextNode(child ?? ""));
    return node;
  }

  // ---------- state ----------
  function applyEvent(ev) {
    if (typeof ev.t === "number" && ev.kind !== "snapshot") state.lastT = ev.t;
    if (ev.progress && ev.kind !== "snapshot") state.progress = ev.progress;
    // The server side marks what it logs, so this list equals a late console's snapshot.
    if (ev.logged && ev.kind !== "snapshot") pushLog(logEntry(ev));
    switch (ev.kind) {
      case "snapshot": return applySnapshot(ev);
      case "session": state.session = { ...(state.session || {}), ...ev }; break;
      case "connection":
        state.waitingHeadset = null; // it got a session
        state.headset = { ...state.headset, connected: Boolean(ev.connected), device_id: ev.device_id ?? state.headset.device_id };
        break;
      case "heartbeat":
        state.headset = { ...state.headset, connected: true, last_heartbeat: ev.received_at ?? Date.now() / 1000 };
        if (ev.latency_ms != null) state.headset.latency_ms = ev.latency_ms;
        renderHeadset();
        return;
      case "phase":
        applyPhase(ev);
        if (state.lobby && FINAL_PHASES.has(ev.phase)) {
          $("setup-participant").value = ""; // the card now proposes the ledger's next
          requestProposal();
        }
        break;
      case "trial": applyTrial(ev); break;
      case "step":
        if (state.trial && ev.trial_id && state.trial.trial_id && ev.trial_id !== state.trial.trial_id) break;
        if (state.trial && ev.attempt && state.trial.attempt && ev.attempt !== state.trial.attempt) break;
        state.step = ev;
        if (ev.pose) state.path.push(ev.pose);
        break;
      case "ranking": applyRanking(ev); break;
      case "questionnaire": state.questionnaire.push(...questionnaireAnswers(ev)); break;
      case "form": state.forms[ev.form] = {}; break;
      case "log": case "control": case "rejected": break;
      case "control_result": showControlResult(ev); return;
      case "setup_result": showSetupResult(ev); return;
      case "lobby": followSession(ev.started); return;
      case "headset_waiting":
        state.waitingHeadset = { device_id: ev.device_id, at: ev.received_at ?? Date.now() / 1000 };
        renderSetup();
        return;
      case "takeover":
        // protocol 1.3: another headset asked for the session (device_busy) until Allow
        state.takeoverRequest = ev.event === "takeover_refused" ? ev : null;
        renderTakeover();
        return;
      default: return;
    }
    render(ev.kind);
  }

  // A server with several sessions (xvr simulate): choose which one this console follows.
  function renderParticipantChoice(snap) {
    const select = $("participant-select");
    const participants = snap.participants || [];
    select.hidden = participants.length < 2;
    if (select.hidden) return;
    select.replaceChildren(...participants.map((p) => {
      const option = el("option", { value: p }, p);
      if (p === snap.participant) option.selected = true;
      return option;
    }));
  }

  function applySnapshot(snap) {
    renderParticipantChoice(snap);
    state.session = snap.session || null;
    state.headset = snap.headset || { connected: false };
    state.trialConditions = new Map();
    state.blockTimes = new Map((snap.block_times || []).map((b) => [b.block, { start: b.start, end: b.end, condition: b.condition }]));
    state.firstT = snap.started_t ?? null;
    state.lastT = snap.last_t ?? null;
    state.endT = null;
    state.phase = { phase: "setup" };
    state.paused = false;
    if (snap.trial) applyTrial(snap.trial); else state.trial = null;
    if (snap.phase) applyPhase(snap.phase);
    if (snap.paused != null) state.paused = Boolean(snap.paused);
    state.path = (snap.path || []).slice();
    state.step = snap.step || null;
    state.frame = state.trial && state.trial.scene ? SceneView.bounds(state.trial.scene, state.path) : null;
    state.rankings = new Map();
    state.lastRanking = null;
    for (const r of snap.rankings || []) applyRanking(r);
    state.takeoverRequest = (snap.session && snap.session.takeover_request) || null;
    renderTakeover();
    state.questionnaire = (snap.questionnaire || []).flatMap(questionnaireAnswers);
    state.forms = { ...(snap.forms || {}) };
    state.log = [];
    logShown = 0;
    $("event-log").replaceChildren();
    for (const entry of snap.log || []) pushLog(logEntry(entry));
    state.progress = snap.progress || null;
    state.lobby = snap.lobby || null;
    state.server = snap.server || null;
    applyVocabulary(snap.controls);
    if (state.lobby) {
      state.proposal = state.lobby.proposal || null;
      if (!$("setup-study").value) $("setup-study").value = state.lobby.study || "";
    }
    render("snapshot");
  }

  // The trial's number in its block, read from the protocol's trial id ("B2-T07", "T1").
  function trialNumber(ev) {
    const match = /T(\d+)$/.exec(ev.trial_id || "");
    return match ? Number(match[1]) : null;
  }

  // Training trials have the protocol's ids "T1", "T2" (study trials "B1-T01").
  function isTraining(ev) {
    return /^T\d+$/.test(ev.trial_id);
  }

  function trialsInBlock(block) {
    const s = state.session || {};
    const entry = (s.order || []).find((b) => b.block === block);
    if (entry && entry.scenarios && entry.scenarios.length) return entry.scenarios.length;
    return s.trials_per_block ?? 12;
  }

  const SERVER_TRIAL_STEPS = { trial_ready: "waiting for the A press", driving: "robot driving", ranking: "ranking" };

  // Phase events, in the console's terms: "training" or "trial" (with step_name), or a form phase.
  function applyPhase(ev) {
    const t = ev.t ?? state.lastT ?? 0;
    state.firstT = state.firstT ?? t;
    if (ev.block != null && ev.block > 0) {
      const times = state.blockTimes.get(ev.block) || { start: t, end: t, condition: ev.condition };
      times.end = t;
      state.blockTimes.set(ev.block, times);
    }
    if (ev.phase === "done" || ev.phase === "aborted") state.endT = t;
    if (ev.phase === "paused") {
      state.paused = true;
      return;
    }
    const p = { ...ev };
    if (ev.phase in SERVER_TRIAL_STEPS) {
      p.step_name = SERVER_TRIAL_STEPS[ev.phase];
      p.phase = isTraining(ev) ? "training" : "trial";
      p.trial = trialNumber(ev);
      const training = (state.session && state.session.training) || [];
      p.trials = p.phase === "training" ? training.length : trialsInBlock(ev.block);
      state.trialConditions.set(ev.trial_id, ev.condition);
    }
    state.phase = p;
    state.paused = typeof ev.paused === "boolean" ? ev.paused : false;
  }

  // A trial presented (the headset's trial message): its scene and what the condition shows.
  function applyTrial(ev) {
    const condition = { name: ev.condition, ...ev.visualisation };
    const scene = ev.scenario;
    state.trial = { ...ev, condition, scene, scenario_id: scene.id };
    state.trialConditions.set(ev.trial_id, condition.name);
    state.path = [];
    state.step = null;
    state.frame = scene ? SceneView.bounds(scene, []) : null;
  }

  function applyRanking(ev) {
    const r = { ...ev };
    r.condition = ev.condition ?? state.trialConditions.get(ev.trial_id) ?? null;
    r.training = isTraining(ev);
    r.trial = trialNumber(ev);
    state.rankings.set(ev.trial_id, r);
    state.lastRanking = r;
  }

  // One row per answer of a block's questionnaire.
  function questionnaireAnswers(ev) {
    return Object.entries(ev.answers).map(([item, answer]) => ({ block: ev.block, item, answer }));
  }

  function pushLog(entry) {
    state.log.push(entry);
    if (state.log.length > MAX_LOG) {
      state.log.splice(0, state.log.length - MAX_LOG);
      logShown = Number.POSITIVE_INFINITY; // redraw the list whole
    }
  }

  // A log line for any logged event kind, as the server sent it or as a snapshot replays it.
  // `category` (the list item's data-kind) is control, error, connection, progress or log.
  function logEntry(ev) {
    switch (ev.kind) {
      case "control":
        return { ...ev, category: "control", level: ev.ok === false ? "warning" : "control", source: "console", message: describeControl(ev) };
      case "connection":
        return { ...ev, category: "connection", level: ev.connected ? "info" : "warning", source: "headset",
          message: ev.connected ? `headset ${ev.device_id ?? ""} connected${ev.resumed ? " (resumed its session)" : " (new link)"}` : "headset disconnected" };
      case "rejected":
        return { ...ev, category: "error", level: "error", source: "headset",
          message: `frame refused, ${ev.code}${ev.message_type ? ` (${ev.message_type}${ev.seq != null ? ` seq ${ev.seq}` : ""})` : ""}: ${ev.reason ?? ""}` };
      case "ranking": {
        const where = ev.trial_id ? `${ev.trial_id}${ev.attempt > 1 ? `, attempt ${ev.attempt}` : ""}` : "trial";
        return { ...ev, category: "progress", level: "info", source: "headset",
          message: `${where} ranked · τ ${ev.tau == null ? "n/a" : fmt(ev.tau, 3)}` };
      }
      case "phase":
        return { ...ev, category: "progress", level: "info", source: "server", message: describeMilestone(ev) };
      default:
        return { ...ev, category: ev.level === "error" ? "error" : "log", source: ev.source ?? "server" };
    }
  }

  function describeMilestone(ev) {
    const condition = ev.condition;
    switch (ev.phase) {
      case "consent": return "session opened; waiting for consent";
      case "demographics": return "demographics form";
      case "instructions": return "instructions";
      case "questionnaire": return `questionnaire of block ${ev.block}${condition ? ` (${condition})` : ""}`;
      case "freeform": return "freeform questions";
      case "done": return "session complete";
      case "aborted": return "session aborted";
      default:
        return ev.block ? `block ${ev.block}${condition ? ` · ${condition}` : ""} begins (${ev.trial_id})` : `training begins (${ev.trial_id})`;
    }
  }

  function describeControl(ev) {
    if (ev.ok === false) return `${ev.action} refused: ${ev.reason ?? ev.code ?? ""}`;
    const extra = ev.reason ? `: ${ev.reason}` : ev.note ? `: ${ev.note}` : "";
    const where = ev.trial_id ? ` (${ev.trial_id}${ev.attempt ? `, attempt ${ev.attempt}` : ""})` : "";
    return `${ev.action}${extra}${where}`;
  }

  function isStudyRanking(r) {
    return !r.training && r.condition != null;
  }

  // Mean of the finite taus of the last attempt of every study trial, per condition.
  function meanTauByCondition() {
    const groups = new Map();
    for (const name of conditionNames()) groups.set(name, []);
    for (const r of state.rankings.values()) {
      if (!isStudyRanking(r)) continue;
      const name = r.condition;
      if (!groups.has(name)) groups.set(name, []);
      if (r.tau != null && Number.isFinite(r.tau)) groups.get(name).push(r.tau);
    }
    return [...groups.entries()].map(([name, taus]) => ({
      name, n: taus.length, mean: taus.length ? taus.reduce((a, b) => a + b, 0) / taus.length : null,
    }));
  }

  function consentConfirmed() {
    if (state.session && state.session.consent === true) return true;
    return state.log.some((e) => e.kind === "control" && e.ok !== false && e.action === "consent");
  }

  // What the summary shows when the server sends none: counted from the events this console saw.
  function derivedSummary() {
    const order = (state.session && state.session.order) || [];
    const study = [...state.rankings.values()].filter(isStudyRanking);
    const endsAttempt = new Set((state.controls && state.controls.ends_attempt) || []);
    const ended = state.log.filter((e) => e.kind === "control" && e.ok !== false && endsAttempt.has(e.action) && e.trial_id);
    const end = state.endT ?? state.lastT;
    return {
      status: state.phase.phase,
      trials_done: study.length,
      trials_total: order.reduce((n, b) => n + ((b.scenarios && b.scenarios.length) || 0), 0) || null,
      aborted_attempts: ended.length,
      duration_s: state.firstT != null && end != null ? end - state.firstT : null,
      block_durations: [...state.blockTimes.entries()].sort((a, b) => a[0] - b[0])
        .map(([block, times]) => ({ block, condition: times.condition, duration_s: times.end - times.start })),
      data_path: state.session && state.session.data_path,
    };
  }

  function conditionNames() {
    const order = (state.session && state.session.order) || [];
    return order.map((b) => b.condition);
  }

  // ---------- rendering ----------
  function render(kind) {
    if (kind === "step") {
      scheduleDraw();
      renderHeadset();
      return;
    }
    renderHeader();
    renderPhase();
    renderSession();
    renderSetup();
    renderControls();
    renderRanking();
    renderTau();
    renderQuestionnaire();
    renderLog();
    renderSummary();
    renderProgress();
    scheduleDraw();
  }

  function scheduleDraw() {
    if (drawPending) return;
    drawPending = true;
    requestAnimationFrame(() => {
      drawPending = false;
      drawScene();
    });
  }

  function drawScene() {
    const canvas = $("scene-canvas");
    const trial = state.trial;
    if (trial && trial.scene) {
      // Grow the frame if the robot drives out of it; never shrink mid-trial.
      const frame = SceneView.bounds(trial.scene, state.path);
      if (state.frame) {
        frame.minX = Math.min(frame.minX, state.frame.minX); frame.maxX = Math.max(frame.maxX, state.frame.maxX);
        frame.minY = Math.min(frame.minY, state.frame.minY); frame.maxY = Math.max(frame.maxY, state.frame.maxY);
      }
      state.frame = frame;
    }
    SceneView.draw(canvas, trial ? {
      scene: trial.scene, condition: trial.condition, path: state.path, step: state.step, frame: state.frame,
    } : null);
    renderViewLabels();
  }

  function renderViewLabels() {
    const trial = state.trial;
    const shows = $("shows-label");
    shows.replaceChildren();
    if (!trial) {
      $("scenario-label").textContent = "no scenario loaded";
      return;
    }
    const condition = trial.condition || {};
    const attempt = trial.attempt && trial.attempt > 1 ? ` · attempt ${trial.attempt}` : "";
    const step = state.step && state.step.step != null ? ` · step ${state.step.step}` : "";
    $("scenario-label").textContent = `scenario ${trial.scenario_id ?? (trial.scene && trial.scene.id) ?? "?"}${attempt}${step}`;
    shows.append(el("span", { class: "muted" }, "participant sees:"));
    shows.append(el("span", { class: `tag ${condition.xai ? "tag-on" : "tag-off"}` }, "XAI outlines"));
    shows.append(el("span", { class: `tag ${condition.lidar ? "tag-on" : "tag-off"}` }, "lidar rays"));
  }

  function renderHeader() {
    const s = state.session;
    const study = (s && s.study) || (state.lobby && $("setup-study").value.trim());
    $("study-name").textContent = study ? `study ${study}` : "study –";
    $("participant-id").textContent = s && s.participant ? `participant ${s.participant}` : "participant –";
    const link = $("console-link");
    link.className = `status ${state.connected ? "status-ok" : "status-bad"}`;
    link.lastElementChild.textContent = state.connected ? "console live" : "console offline";
    renderHeadset();
  }

  function renderHeadset() {
    const h = state.headset || {};
    const box = $("headset-status");
    box.className = `status ${h.connected ? "status-ok" : "status-bad"}`;
    const device = h.device_id ? ` (${h.device_id})` : "";
    $("headset-text").textContent = h.connected ? `headset connected${device}` : "headset not connected";
    $("latency").textContent = `RTT ${h.latency_ms != null ? `${fmt(h.latency_ms, 1)} ms` : "–"}`;
    renderHeartbeat();
  }

  function renderHeartbeat() {
    const h = state.headset || {};
    const node = $("heartbeat");
    if (h.last_heartbeat == null) {
      node.textContent = "heartbeat –";
      return;
    }
    const age = Math.max(0, Date.now() / 1000 - h.last_heartbeat);
    node.textContent = `heartbeat ${age < 60 ? `${age.toFixed(1)} s` : duration(age)} ago`;
    node.style.color = h.connected && age > 5 ? "#fbbf24" : "";
  }

  function phaseSteps() {
    const blocks = (state.session && state.session.order) || [];
    const n = blocks.length;
    const steps = [["consent", "Consent"], ["demographics", "Demographics"], ["instructions", "Instructions"], ["training", "Training"]];
    for (let b = 1; b <= n; b++) {
      steps.push([`block${b}`, `Block ${b} · ${blocks[b - 1].condition}`]);
    }
    steps.push(["freeform", "Freeform"], ["done", "Done"]);
    return steps;
  }

  function currentStepKey() {
    const p = state.phase.phase;
    if (["trial", "block", "questionnaire"].includes(p) && state.phase.block) return `block${state.phase.block}`;
    if (p === "aborted") return "done";
    if (p === "setup" || p === "waiting") return "consent";
    return p;
  }

  function renderPhase() {
    const steps = phaseSteps();
    const key = currentStepKey();
    const index = steps.findIndex(([k]) => k === key);
    const list = $("phase-steps");
    const consent = consentConfirmed();
    list.replaceChildren(...steps.map(([k, label], i) => {
      let cls = i === index ? "current" : i < index ? "done" : "";
      if (k === "consent" && i < index && !consent) cls = "missing"; // passed without a confirmation
      return el("li", { class: cls, "data-step": k, title: cls === "missing" ? "consent was not confirmed in the console" : "" }, label);
    }));
    const p = state.phase;
    const condition = p.condition;
    let title = "Waiting for the session";
    let detail = "";
    switch (p.phase) {
      case "setup": case "waiting": case "consent":
        title = "Before the session";
        detail = setupVisible() ? "choose the study and participant, then start the session" : consentStep();
        break;
      case "demographics": title = "Demographics"; detail = "participant fills in the form"; break;
      case "instructions": title = "Instructions"; break;
      case "training": title = "Training"; detail = `trial ${p.trial ?? "–"} of ${p.trials ?? 2}`; break;
      case "trial": case "block":
        title = `Block ${p.block} of ${steps.length - 6} · ${condition ?? ""}`;
        detail = `trial ${p.trial ?? "–"} of ${p.trials ?? 12}${p.step_name ? ` · ${p.step_name}` : ""}`;
        break;
      case "questionnaire":
        title = `Block ${p.block} of ${steps.length - 6} · ${condition ?? ""}`;
        detail = "questionnaire";
        break;
      case "freeform": title = "Freeform questions"; break;
      case "done": title = "Session complete"; break;
      case "aborted": title = "Session aborted"; break;
      default: title = p.phase || title;
    }
    $("phase-title").textContent = title;
    $("phase-detail").textContent = detail;
    $("paused-banner").hidden = !state.paused;
  }

  // What the experimenter does next before the session begins, given consent and the headset.
  function consentStep() {
    const paired = state.headset && state.headset.connected;
    const device = paired && state.headset.device_id ? ` ${state.headset.device_id}` : "";
    if (consentConfirmed()) return paired ? "consent confirmed; starting" : "consent confirmed; waiting for the headset to connect";
    return paired ? `headset${device} connected; confirm consent to begin`
      : "confirm consent; the headset can connect before or after";
  }

  function renderSession() {
    const s = state.session || {};
    $("fact-study").textContent = s.study ? `${s.study}${s.title ? ` — ${s.title}` : ""}` : "–";
    $("fact-participant").textContent = s.participant
      ? `${s.participant}${s.participant_source ? ` (${s.participant_source})` : ""}` : "–";
    $("fact-token").textContent = s.pairing_token || "–";
    $("fact-data").textContent = s.data_path || "–";
    const consent = $("consent-state");
    const confirmed = consentConfirmed();
    consent.className = `tag ${confirmed ? "tag-ok" : "tag-warn"}`;
    consent.textContent = confirmed ? "consent confirmed" : "consent not confirmed";
    const currentBlock = ["trial", "block", "questionnaire"].includes(state.phase.phase) ? state.phase.block : null;
    $("order-table").tBodies[0].replaceChildren(...orderRows(s, currentBlock, state.phase.phase === "training"));
  }

  // The block order table: per block its condition, scenario set and scenario ids; training first.
  function orderRows(plan, currentBlock, inTraining) {
    const rows = (plan.order || []).map((b) => {
      const name = b.condition;
      const scenarios = (b.scenarios || []).join(" ");
      return el("tr", { class: b.block === currentBlock ? "current" : "" },
        el("td", {}, `${b.block}`), el("td", {}, name ?? ""), el("td", {}, `${b.scenario_set ?? "–"}`),
        el("td", { class: "mono", title: scenarios }, scenarios.length > 40 ? `${scenarios.slice(0, 40)}…` : scenarios));
    });
    if (plan.training && plan.training.length) {
      rows.unshift(el("tr", { class: inTraining ? "current" : "" },
        el("td", {}, "T"), el("td", {}, "training"), el("td", {}, "–"), el("td", { class: "mono" }, plan.training.join(" "))));
    }
    return rows;
  }

  // ---------- before the session (xvr serve without --participant) ----------
  function hasSession() {
    return Boolean(state.session && state.session.participant);
  }

  function setupVisible() {
    return Boolean(state.lobby) && (!hasSession() || FINAL_PHASES.has(state.phase.phase));
  }

  function renderSetup() {
    const card = $("setup-card");
    card.hidden = !setupVisible();
    if (card.hidden) return;
    const studies = state.lobby.studies || [];
    $("setup-studies").replaceChildren(...studies.map((name) => el("option", { value: name })));
    const p = state.proposal;
    const box = $("setup-proposal");
    if (p && p.participant) {
      const what = p.resume ? "resumes its interrupted session" : "starts a new session";
      box.replaceChildren(
        el("div", {}, el("span", { class: "who" }, p.participant), ` ${p.source} · ${what}`),
        el("div", { class: "muted" }, `ledger: ${p.ledger_status} · recorded: ${p.recorded ?? "nothing"} · data: ${p.data_path}`),
        ...(p.problem ? [el("div", { class: "problem" }, p.problem)] : []));
      $("setup-order").tBodies[0].replaceChildren(...orderRows(p, null, false));
    } else {
      box.replaceChildren(el("div", { class: "problem" }, (p && p.problem) || "no proposal yet"));
      $("setup-order").tBodies[0].replaceChildren();
    }
    renderInterrupted((p && p.interrupted) || []);
    const token = state.server && state.server.pairing_token;
    const waiting = state.waitingHeadset;
    const age = waiting ? Date.now() / 1000 - waiting.at : null;
    $("setup-headset").replaceChildren(
      el("div", {}, "pairing token ", el("span", { class: "mono" }, token || "–")),
      el("div", { class: waiting && age < 10 ? "ok" : "muted" }, waiting && age < 10
        ? `headset ${waiting.device_id} is on the network, waiting for the session`
        : "no headset has tried to connect yet"));
    const button = $("btn-start");
    const study = $("setup-study").value.trim();
    button.disabled = !state.connected || !p || !p.participant || Boolean(p.problem) || p.study !== study;
    button.textContent = p && p.participant ? `${p.resume ? "Resume" : "Start"} ${p.participant}` : "Start session";
  }

  // Numbers in progress in the ledger (interrupted sessions first), with how far they got, so no
  // number is left in progress and its block order unrun.
  function renderInterrupted(list) {
    $("setup-interrupted").hidden = list.length === 0;
    $("setup-interrupted-list").replaceChildren(...list.map((w) => el("li", { "data-participant": w.participant },
      el("span", { class: "who" }, w.participant),
      el("span", { class: "progress" }, `${w.trials_done} of ${w.trials_total} trials recorded${w.problem ? ` (${w.problem})` : ""}`),
      ...(w.resumable ? [el("button", { class: "btn", type: "button", "data-action": "resume" }, `Resume ${w.participant}`)] : []),
      ...(w.recorded === "completed" ? [] : [el("button", { class: "btn btn-danger", type: "button", "data-action": "abort" }, `Abort ${w.participant}`)]))));
  }

  function onInterruptedClick(event) {
    const button = event.target.closest("button[data-action]");
    if (!button) return;
    const participant = button.closest("li").dataset.participant;
    if (button.dataset.action === "resume") {
      $("setup-participant").value = participant;
      sendSetup("start");
      return;
    }
    const reason = $("setup-abort-reason").value.trim();
    if (!reason && needs("setup_needs_reason", "abort")) {
      setupFeedback(`type why ${participant} is aborted in the reason field first`, "error");
      $("setup-abort-reason").focus();
      return;
    }
    if (!socket || socket.readyState !== WebSocket.OPEN) {
      setupFeedback("not connected to the server", "error");
      return;
    }
    requestCounter += 1;
    socket.send(JSON.stringify({ kind: "setup", action: "abort", study: $("setup-study").value.trim(),
      participant, reason, request_id: requestCounter }));
  }

  function setupFeedback(text, kind) {
    const node = $("setup-feedback");
    node.textContent = text;
    node.className = `feedback ${kind}`;
  }

  function requestProposal() {
    clearTimeout(proposeTimer);
    proposeTimer = setTimeout(() => sendSetup("propose"), 250);
  }

  function sendSetup(action) {
    if (!socket || socket.readyState !== WebSocket.OPEN) {
      setupFeedback("not connected to the server", "error");
      return;
    }
    const study = $("setup-study").value.trim();
    const typed = $("setup-participant").value.trim();
    // Start exactly whom the card shows: the ledger's next may have moved on since.
    const shown = state.proposal && state.proposal.study === study ? state.proposal.participant : null;
    const participant = typed || (action === "start" ? shown : null) || null;
    requestCounter += 1;
    socket.send(JSON.stringify({ kind: "setup", action, study, participant, request_id: requestCounter }));
  }

  function showSetupResult(reply) {
    if (reply.proposal) state.proposal = reply.proposal;
    else if (!reply.ok && reply.action === "propose") state.proposal = { problem: reply.error };
    if (reply.action === "start") {
      setupFeedback(reply.ok ? `${reply.proposal.participant} started` : reply.error, reply.ok ? "ok" : "error");
    } else if (reply.action === "abort") {
      if (reply.ok) $("setup-abort-reason").value = "";
      setupFeedback(reply.ok ? "the interrupted session is recorded as aborted; its recording is kept"
        : reply.error, reply.ok ? "ok" : "error");
    } else {
      setupFeedback("", "");
    }
    renderSetup();
  }

  // A session was started (by this console or another): follow it with a fresh snapshot. The
  // address becomes the bare one, so a reload or a bookmark follows the live session, not this one.
  function followSession(participant) {
    if (!participant) return;
    followed = participant; // for this page's reconnects only
    const url = new URL(location.href);
    if (url.searchParams.has("participant")) {
      url.searchParams.delete("participant");
      history.replaceState(null, "", url);
    }
    if (socket) socket.close(); // the close handler reconnects to the new session
  }

  function renderControls() {
    const p = state.phase.phase;
    const live = state.connected && hasSession();
    const final = FINAL_PHASES.has(p);
    $("btn-pause").hidden = state.paused;
    $("btn-resume").hidden = !state.paused;
    $("btn-pause").disabled = !live || final || p === "consent"; // nothing runs before consent
    $("btn-resume").disabled = !live || final;
    $("btn-repeat").disabled = !live || !TRIAL_PHASES.has(p);
    $("btn-skip").disabled = !live || !TRIAL_PHASES.has(p);
    $("btn-abort").disabled = !live || final;
    $("btn-note").disabled = !state.connected;
    $("btn-consent").hidden = !(live && !consentConfirmed() && !final);
  }

  function objectLabel(id) {
    const scene = state.trial && state.trial.scene;
    const o = scene && scene.obstacles.find((x) => x.id === id);
    return o ? `${id} · ${o.class}` : `${id}`;
  }

  function renderRanking() {
    const r = state.lastRanking;
    const body = $("ranking-table").tBodies[0];
    if (!r) {
      body.replaceChildren();
      $("ranking-label").textContent = "none yet";
      $("ranking-tau").textContent = "–";
      return;
    }
    $("ranking-label").textContent = r.training ? `training trial ${r.trial ?? ""}` : `block ${r.block ?? "–"} · ${r.condition ?? ""} · trial ${r.trial ?? "–"}`;
    const truth = r.ground_truth;
    const importance = r.importance;
    const rows = (r.ranking || []).map((id, i) => el("tr", {},
      el("td", {}, `${i + 1}`),
      el("td", { class: truth[i] === id ? "match" : "" }, objectLabel(id)),
      el("td", {}, truth[i] != null ? objectLabel(truth[i]) : "–"),
      el("td", {}, truth[i] != null ? fmt(importance[truth[i]], 3) : "–")));
    body.replaceChildren(...rows);
    $("ranking-tau").textContent = r.tau == null ? "n/a (constant ground truth)" : fmt(r.tau, 3);
  }

  function renderTau() {
    const rows = meanTauByCondition().map(({ name, n, mean }) => {
      const bar = el("div", { class: `bar${mean != null && mean < 0 ? " neg" : ""}` });
      bar.style.width = `${mean == null ? 0 : Math.round(Math.abs(mean) * 100)}%`;
      return el("tr", { "data-condition": name }, el("td", {}, name), el("td", {}, `${n}`),
        el("td", { class: "mean" }, fmt(mean, 3)), el("td", { style: "width: 35%" }, bar));
    });
    $("tau-table").tBodies[0].replaceChildren(...rows);
  }

  function renderQuestionnaire() {
    const answers = state.questionnaire;
    const table = $("questionnaire-table");
    const items = (state.session && state.session.questionnaire_items) || [...new Set(answers.map((a) => a.item))].sort();
    const reverse = new Set((state.session && state.session.reverse_coded) || []);
    const blocks = ((state.session && state.session.order) || []).map((b) => ({ block: b.block, name: b.condition }));
    for (const a of answers) if (!blocks.some((b) => b.block === a.block)) blocks.push({ block: a.block, name: "" });
    table.tHead.replaceChildren(el("tr", {}, el("th", {}, "item"), ...blocks.map((b) => el("th", {}, `B${b.block} ${b.name ?? ""}`))));
    const value = (item, block) => {
      const hit = answers.filter((a) => a.item === item && a.block === block).pop();
      return hit ? `${hit.answer}` : "";
    };
    table.tBodies[0].replaceChildren(...items.map((item) => el("tr", {},
      el("td", {}, `${item}${reverse.has(item) ? " (r)" : ""}`),
      ...blocks.map((b) => el("td", { "data-item": item, "data-block": `${b.block}` }, value(item, b.block))))));
    const forms = $("forms");
    forms.replaceChildren(...Object.entries(state.forms).flatMap(([form, values]) => {
      const answers = Object.entries(values || {});
      if (!answers.length) return [el("div", { class: "form-answer" }, el("b", {}, form), "received and recorded")];
      return [el("div", { class: "muted" }, form),
        ...answers.map(([k, v]) => el("div", { class: "form-answer" }, el("b", {}, k), `${v}`))];
    }));
  }

  // Newest first; only the entries not yet shown are added (a session logs every control,
  // error, connection, ranking and milestone, so the list is never rebuilt per event).
  function renderLog() {
    const list = $("event-log");
    if (logShown > state.log.length) {
      list.replaceChildren();
      logShown = 0;
    }
    const fresh = state.log.slice(logShown).map((e) => el("li", { class: e.level || "info", "data-kind": e.category || "log" },
      el("span", { class: "t" }, clock(e.received_at ?? e.t)), el("span", { class: "src" }, e.source || e.level || ""),
      el("span", { class: "msg" }, e.message || "")));
    if (fresh.length) list.prepend(...fresh.reverse());
    logShown = state.log.length;
    const errors = state.log.filter((e) => e.category === "error").length;
    $("log-count").textContent = `${state.log.length} entries${errors ? ` · ${errors} refused frames` : ""}`;
  }

  // Trial x of N, elapsed and expected end, from the server side's SessionPace; the clocks tick.
  function renderProgress() {
    const p = state.progress;
    const final = FINAL_PHASES.has(state.phase.phase);
    const now = Date.now() / 1000;
    const total = p && p.trials_total;
    let trial = "trial – of –";
    if (p && total) {
      const inTrial = p.trial != null && p.trials_done < p.trial && !final;
      trial = inTrial ? `trial ${p.trial} of ${total}` : `${p.trials_done} of ${total} trials done`;
    }
    $("progress-trial").textContent = trial;
    const ticking = p && p.at != null && !final && state.connected;
    const elapsed = p && p.elapsed_s != null ? p.elapsed_s + (ticking ? Math.max(0, now - p.at) : 0) : null;
    $("progress-elapsed").textContent = `elapsed ${stopwatch(elapsed)}`;
    const end = $("progress-end");
    if (final) {
      end.textContent = `ended ${clock(state.progress && state.progress.at)}`;
    } else if (p && p.expected_end_at != null) {
      const left = p.expected_end_at - now;
      end.textContent = `expected end ${clock(p.expected_end_at)} (${left <= 0 ? "any moment" : left < 90 ? `in ${Math.round(left)} s` : `in ${Math.round(left / 60)} min`})`;
      end.title = `${p.trials_total - p.trials_done} trials to go at ${fmt(p.mean_trial_s, 0)} s per trial so far`;
    } else {
      end.textContent = "expected end – (after the first trial)";
    }
  }

  function stopwatch(s) {
    if (s == null || !Number.isFinite(s)) return "–";
    const total = Math.floor(s);
    const h = Math.floor(total / 3600);
    const mm = String(Math.floor((total % 3600) / 60)).padStart(h ? 2 : 1, "0");
    const ss = String(total % 60).padStart(2, "0");
    return h ? `${h}:${mm}:${ss}` : `${mm}:${ss}`;
  }

  function renderSummary() {
    const card = $("summary-card");
    // The server sends no summary: the page derives it from what it saw (docs/console.md).
    const s = FINAL_PHASES.has(state.phase.phase) ? derivedSummary() : null;
    card.hidden = !s;
    if (!s) return;
    $("summary-state").textContent = s.status;
    $("summary-state").className = `tag ${s.status === "aborted" ? "tag-bad" : "tag-ok"}`;
    const means = Object.fromEntries(meanTauByCondition().map((c) => [c.name, c.mean]));
    const facts = [
      ["trials done", `${s.trials_done ?? "–"}${s.trials_total ? ` of ${s.trials_total}` : ""}`],
      ["aborted attempts", `${s.aborted_attempts ?? 0}`],
      ["session", duration(s.duration_s)],
      ...(s.block_durations || []).map((b) => [`block ${b.block} ${b.condition ?? ""}`, duration(b.duration_s)]),
      ...Object.entries(means).map(([name, mean]) => [`mean τ ${name}`, fmt(mean, 3)]),
      ["data", s.data_path || "–"],
    ];
    $("summary-facts").replaceChildren(...facts.flatMap(([k, v]) => [el("dt", {}, k), el("dd", { class: k === "data" ? "mono" : "" }, v)]));
  }

  // ---------- controls ----------
  function feedback(text, kind) {
    const node = $("control-feedback");
    node.textContent = text;
    node.className = `feedback ${kind}`;
  }

  function showControlResult(reply) {
    if (reply.ok) {
      feedback(`${reply.action} applied`, "ok");
      if (needs("needs_reason", reply.action)) $("reason-input").value = "";
      if (needs("needs_note", reply.action)) $("note-input").value = "";
    } else {
      feedback(reply.error || `${reply.action} refused`, "error");
    }
  }

  // Another headset asked for the running session: show who, with an Allow button.
  function renderTakeover() {
    let box = document.getElementById("takeover-request");
    const request = state.takeoverRequest;
    if (!request) {
      if (box) box.hidden = true;
      return;
    }
    if (!box) {
      box = el("div", { id: "takeover-request", class: "takeover-request", role: "alert" },
        el("span", { id: "takeover-text" }),
        el("button", { id: "takeover-allow", type: "button" }, "Allow"));
      box.querySelector("button").addEventListener("click", () => control("allow_takeover"));
      document.body.prepend(box);
    }
    $("takeover-text").textContent = `Headset ${request.device_id} asks to take over this session ` +
      `from ${request.connected_device_id ?? "the connected headset"}. `;
    box.hidden = false;
  }

  // The vocabulary comes from the server: which actions exist, which need a reason or a note.
  function applyVocabulary(vocabulary) {
    state.controls = vocabulary || null;
    if (!state.controls) return;
    for (const id of ["reason-input", "note-input", "setup-abort-reason"]) $(id).maxLength = state.controls.max_text_chars;
  }

  function needs(what, action) {
    return Boolean(state.controls && (state.controls[what] || []).includes(action));
  }

  const ACTION_WORDS = { repeat: "repeat the trial", skip: "skip the trial", abort: "abort the session" };

  // One control: refused here if the server does not offer it or it lacks its reason or note.
  function control(action) {
    if (!state.controls || !state.controls.actions.includes(action)) {
      feedback(`the server offers no "${action}" control`, "error");
      return;
    }
    const extra = {};
    if (needs("needs_reason", action)) {
      extra.reason = withReason(ACTION_WORDS[action] || action);
      if (!extra.reason) return;
    }
    if (needs("needs_note", action)) {
      extra.note = withNote();
      if (!extra.note) return;
    }
    if (needs("needs_device", action)) {
      // Allow names the headset the experimenter sees asking, not whoever knocked last.
      extra.device_id = state.takeoverRequest ? state.takeoverRequest.device_id : null;
      if (!extra.device_id) return;
    }
    send(action, extra);
  }

  function send(action, extra = {}) {
    if (!socket || socket.readyState !== WebSocket.OPEN) {
      feedback("not connected to the server", "error");
      return;
    }
    requestCounter += 1;
    socket.send(JSON.stringify({ kind: "control", action, request_id: requestCounter, ...extra }));
  }

  function withReason(action) {
    const input = $("reason-input");
    const reason = input.value.trim();
    if (!reason) {
      input.classList.add("invalid");
      input.focus();
      feedback(`a reason is required to ${action}`, "error");
      return null;
    }
    input.classList.remove("invalid");
    return reason;
  }

  function withNote() {
    const input = $("note-input");
    const note = input.value.trim();
    if (!note) {
      input.classList.add("invalid");
      feedback("type the note first", "error");
      return null;
    }
    input.classList.remove("invalid");
    return note;
  }

  let abortArmed = null;
  function bindControls() {
    for (const action of ["pause", "resume", "consent", "repeat", "skip", "note"]) {
      $(`btn-${action}`).addEventListener("click", () => control(action));
    }
    $("setup-study").addEventListener("input", requestProposal);
    $("setup-participant").addEventListener("input", requestProposal);
    $("setup-interrupted-list").addEventListener("click", onInterruptedClick);
    $("btn-next").addEventListener("click", () => {
      $("setup-participant").value = "";
      requestProposal();
    });
    $("btn-start").addEventListener("click", () => {
      $("btn-start").disabled = true; // one click, one session
      sendSetup("start");
    });
    $("btn-abort").addEventListener("click", () => {
      if (needs("needs_reason", "abort") && !withReason(ACTION_WORDS.abort)) return;
      const button = $("btn-abort");
      if (!abortArmed) {
        button.classList.add("armed");
        button.textContent = "Click again to abort";
        abortArmed = setTimeout(disarmAbort, 4000);
        return;
      }
      disarmAbort();
      control("abort");
    });
    $("reason-input").addEventListener("input", (e) => e.target.classList.remove("invalid"));
    $("participant-select").addEventListener("change", (e) => {
      const url = new URL(location.href);
      url.searchParams.set("participant", e.target.value);
      location.assign(url);
    });
    $("note-input").addEventListener("keydown", (e) => { if (e.key === "Enter") control("note"); });
    $("login-form").addEventListener("submit", (e) => {
      e.preventDefault();
      token = $("login-token").value.trim();
      const url = new URL(location.href);
      url.searchParams.set("token", token);
      history.replaceState(null, "", url);
      $("login").hidden = true;
      connect();
    });
  }

  function disarmAbort() {
    clearTimeout(abortArmed);
    abortArmed = null;
    const button = $("btn-abort");
    button.classList.remove("armed");
    button.textContent = "Abort session";
  }

  // ---------- connection ----------
  function connect() {
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    const query = new URLSearchParams();
    if (token) query.set("token", token);
    if (followed) query.set("participant", followed);
    const search = query.toString() ? `?${query}` : "";
    socket = new WebSocket(`${scheme}://${location.host}/ws/console${search}`);
    socket.addEventListener("open", () => { reconnectDelay = 500; });
    socket.addEventListener("message", (message) => {
      if (!state.connected) { state.connected = true; }
      applyEvent(JSON.parse(message.data));
    });
    socket.addEventListener("close", (event) => {
      state.connected = false;
      render("close");
      if (event.code === UNAUTHORIZED) {
        $("login-reason").textContent = event.reason
          ? `The server refused this console: ${event.reason}. Enter the pairing token that xvr serve printed.`
          : "Enter the pairing token that xvr serve printed.";
        $("login").hidden = false;
        return;
      }
      setTimeout(connect, reconnectDelay);
      reconnectDelay = Math.min(reconnectDelay * 2, 5000);
    });
  }

  document.addEventListener("DOMContentLoaded", () => {
    bindControls();
    render("init");
    setInterval(() => { renderHeartbeat(); renderProgress(); }, 500);
    connect();
  });
})();
