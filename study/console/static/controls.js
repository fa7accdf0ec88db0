// The experimenter's controls (pause, resume, consent, repeat, skip, abort, note) and the
// takeover card. Which actions exist and which need a reason or a note is the server's control
// vocabulary (the snapshot's `controls`); `app` is console.js's state ({view, connected, send}).

import { $, el } from "./dom.js";
import { FINAL_PHASES } from "./fold.js";
import { clock } from "./format.js";
import { hasSession } from "./render.js";

const TRIAL_PHASES = new Set(["training", "trial"]);
const ACTION_WORDS = { repeat: "repeat the trial", skip: "skip the trial", abort: "abort the session" };
const ABORT_ARMED_MS = 4000;

let abortArmed = null;

/** Whether the server's vocabulary says `action` needs `what` ("needs_reason", "needs_note", ...). */
export function needs(app, what, action) {
  const vocabulary = app.view.controls;
  return Boolean(vocabulary && (vocabulary[what] || []).includes(action));
}

export function applyVocabulary(app) {
  const vocabulary = app.view.controls;
  if (!vocabulary) return;
  for (const id of ["reason-input", "note-input", "setup-abort-reason"]) $(id).maxLength = vocabulary.max_text_chars;
}

function feedback(text, kind) {
  const node = $("control-feedback");
  node.textContent = text;
  node.className = `feedback ${kind}`;
}

/** The server's answer to a control. */
export function showControlResult(app, reply) {
  if (reply.ok) {
    feedback(`${reply.action} applied`, "ok");
    if (needs(app, "needs_reason", reply.action)) $("reason-input").value = "";
    if (needs(app, "needs_note", reply.action)) $("note-input").value = "";
  } else {
    feedback(reply.error || `${reply.action} refused`, "error");
  }
}

export function renderControls(app) {
  const view = app.view;
  const p = view.phase.phase;
  const live = app.connected && hasSession(view);
  const final = FINAL_PHASES.has(p);
  $("btn-pause").hidden = view.paused;
  $("btn-resume").hidden = !view.paused;
  $("btn-resume").textContent = view.pauseCode === "away" ? "Resume without the participant" : "Resume";
  $("btn-pause").disabled = !live || final || p === "consent"; // nothing runs before consent
  $("btn-resume").disabled = !live || final;
  $("btn-repeat").disabled = !live || !TRIAL_PHASES.has(p);
  $("btn-skip").disabled = !live || !TRIAL_PHASES.has(p);
  $("btn-abort").disabled = !live || final;
  $("btn-note").disabled = !app.connected;
  $("btn-consent").hidden = !(live && !view.consent && !final);
  renderTakeover(app);
}

// One card per device asking for the running session: which device, from which, how often and
// since when, with Allow for that device (two clicks: the first arms it).
function renderTakeover(app) {
  const requests = FINAL_PHASES.has(app.view.phase.phase) ? [] : app.view.takeover;
  const card = $("takeover-card");
  card.hidden = requests.length === 0;
  const armed = card.dataset.armed || "";
  $("takeover-list").replaceChildren(...requests.map((k) => {
    const button = el("button", { class: `btn btn-primary${armed === k.device_id ? " armed" : ""}`, type: "button", "data-device": k.device_id },
      armed === k.device_id ? `Click again to hand the session to ${k.device_id}` : `Allow ${k.device_id}`);
    button.disabled = !app.connected;
    return el("li", { "data-device": k.device_id },
      el("div", { class: "who" }, `Headset ${k.device_id}`),
      el("div", {}, `asks to take over this session from ${k.connected_device_id ?? "the connected headset"}`),
      el("div", { class: "muted" }, `${k.knocks === 1 ? "once" : `${k.knocks} times`}, first at ${clock(k.first_at)}, last at ${clock(k.last_at)}`),
      button);
  }));
}

// One control: refused here if the server does not offer it or it lacks its reason or note.
function control(app, action, extra = {}) {
  const vocabulary = app.view.controls;
  if (!vocabulary || !vocabulary.actions.includes(action)) {
    feedback(`the server offers no "${action}" control`, "error");
    return;
  }
  if (needs(app, "needs_reason", action)) {
    extra.reason = withReason(ACTION_WORDS[action] || action);
    if (!extra.reason) return;
  }
  if (needs(app, "needs_note", action)) {
    extra.note = withNote();
    if (!extra.note) return;
  }
  if (!app.send({ kind: "control", action, ...extra })) feedback("not connected to the server", "error");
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

function disarmAbort() {
  clearTimeout(abortArmed);
  abortArmed = null;
  const button = $("btn-abort");
  button.classList.remove("armed");
  button.textContent = "Abort session";
}

export function bindControls(app) {
  for (const action of ["pause", "resume", "consent", "repeat", "skip", "note"]) {
    $(`btn-${action}`).addEventListener("click", () => control(app, action));
  }
  $("btn-abort").addEventListener("click", () => {
    if (needs(app, "needs_reason", "abort") && !withReason(ACTION_WORDS.abort)) return;
    const button = $("btn-abort");
    if (!abortArmed) {
      button.classList.add("armed");
      button.textContent = "Click again to abort";
      abortArmed = setTimeout(disarmAbort, ABORT_ARMED_MS);
      return;
    }
    disarmAbort();
    control(app, "abort");
  });
  $("reason-input").addEventListener("input", (e) => e.target.classList.remove("invalid"));
  $("note-input").addEventListener("keydown", (e) => { if (e.key === "Enter") control(app, "note"); });
  let takeoverTimer = null;
  $("takeover-list").addEventListener("click", (event) => {
    const button = event.target.closest("button[data-device]");
    if (!button) return;
    const card = $("takeover-card");
    const device = button.dataset.device;
    clearTimeout(takeoverTimer);
    if (card.dataset.armed !== device) {
      card.dataset.armed = device;
      takeoverTimer = setTimeout(() => { card.dataset.armed = ""; renderTakeover(app); }, ABORT_ARMED_MS);
    } else {
      card.dataset.armed = "";
      control(app, "allow_takeover", { device_id: device });
    }
    renderTakeover(app);
  });
}
