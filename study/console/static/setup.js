// The Before-the-session card of a server started without --participant: the proposal for the
// next participant, the interrupted sessions with Resume / Abort, the Start button. `app` is
// console.js's state ({view, connected, proposal, send}).

import { $, el } from "./dom.js";
import { FINAL_PHASES } from "./fold.js";
import { statusWords } from "./describe.js";
import { clock } from "./format.js";
import { hasSession, orderRows } from "./render.js";

const WAITING_FRESH_S = 10; // a waiting headset retries every few seconds; older: gone

let proposeTimer = null;

/** Whether the card shows: a lobby server with no session running. */
export function setupVisible(app) {
  const view = app.view;
  return Boolean(view.lobby) && (!hasSession(view) || FINAL_PHASES.has(view.phase.phase));
}

export function renderSetup(app) {
  const card = $("setup-card");
  card.hidden = !setupVisible(app);
  if (card.hidden) return;
  $("setup-studies").replaceChildren(...(app.view.lobby.studies || []).map((name) => el("option", { value: name })));
  const p = app.proposal;
  const box = $("setup-proposal");
  if (p && p.participant) {
    const what = p.resume ? "resumes its interrupted session" : "starts a new session";
    box.replaceChildren(
      el("div", {}, el("span", { class: "who" }, p.participant), ` ${p.source} · ${what}`),
      el("div", { class: "muted" }, `ledger: ${statusWords(p.ledger_status)} · recorded: ${statusWords(p.recorded)} · data: ${p.data_path}`),
      ...(p.problem ? [el("div", { class: "problem" }, p.problem)] : []));
    $("setup-order").tBodies[0].replaceChildren(...orderRows(p, null, false));
  } else {
    box.replaceChildren(el("div", { class: "problem" }, (p && p.problem) || "no proposal yet"));
    $("setup-order").tBodies[0].replaceChildren();
  }
  renderInterrupted((p && p.interrupted) || []);
  const token = app.view.server && app.view.server.pairing_token;
  $("setup-headset").replaceChildren(
    el("div", {}, "pairing token ", el("span", { class: "mono" }, token || "–")),
    headsetLine(app.view));
  const button = $("btn-start");
  const study = $("setup-study").value.trim();
  button.disabled = !app.connected || !p || !p.participant || Boolean(p.problem) || p.study !== study;
  button.textContent = p && p.participant ? `${p.resume ? "Resume" : "Start"} ${p.participant}` : "Start session";
}

// Which headset the card knows of: connected (to the session that just ended), waiting for a
// session, or none yet.
function headsetLine(view) {
  const waiting = view.waitingHeadset;
  const age = waiting && waiting.at != null ? Date.now() / 1000 - waiting.at : null;
  if (waiting && age != null && age < WAITING_FRESH_S) {
    return el("div", { class: "ok" }, `headset ${waiting.device_id} is on the network, waiting for the session`);
  }
  if (view.headset && view.headset.connected) {
    const device = view.headset.device_id ? ` ${view.headset.device_id}` : "";
    return el("div", { class: "ok" }, `headset${device} is connected; it joins the next session started`);
  }
  if (waiting) return el("div", { class: "muted" }, `headset ${waiting.device_id} last tried to connect at ${clock(waiting.at)}`);
  return el("div", { class: "muted" }, "no headset has tried to connect yet");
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

function setupFeedback(text, kind) {
  const node = $("setup-feedback");
  node.textContent = text;
  node.className = `feedback ${kind}`;
}

/** Ask the server for the card's proposal, a moment after the last keystroke. */
export function requestProposal(app) {
  clearTimeout(proposeTimer);
  proposeTimer = setTimeout(() => sendSetup(app, "propose"), 250);
}

function sendSetup(app, action, extra = {}) {
  const study = $("setup-study").value.trim();
  const typed = $("setup-participant").value.trim();
  // Start exactly whom the card shows: the ledger's next may have moved on since.
  const shown = app.proposal && app.proposal.study === study ? app.proposal.participant : null;
  const participant = typed || (action === "start" ? shown : null) || null;
  if (!app.send({ kind: "setup", action, study, participant, ...extra })) setupFeedback("not connected to the server", "error");
}

/** The server's answer to a setup request. */
export function showSetupResult(app, reply) {
  if (reply.proposal) app.proposal = reply.proposal;
  else if (!reply.ok && reply.action === "propose") app.proposal = { problem: reply.error };
  if (reply.action === "start") {
    setupFeedback(reply.ok ? `${reply.proposal.participant} started` : reply.error, reply.ok ? "ok" : "error");
  } else if (reply.action === "abort") {
    if (reply.ok) $("setup-abort-reason").value = "";
    setupFeedback(reply.ok ? "the interrupted session is recorded as aborted; its recording is kept" : reply.error, reply.ok ? "ok" : "error");
  } else {
    setupFeedback("", "");
  }
  renderSetup(app);
}

/** A session ended: the card proposes the ledger's next participant. */
export function proposeNext(app) {
  $("setup-participant").value = "";
  requestProposal(app);
}

export function bindSetup(app, needsReason) {
  $("setup-study").addEventListener("input", () => requestProposal(app));
  $("setup-participant").addEventListener("input", () => requestProposal(app));
  $("btn-next").addEventListener("click", () => proposeNext(app));
  $("btn-start").addEventListener("click", () => {
    $("btn-start").disabled = true; // one click, one session
    sendSetup(app, "start");
  });
  $("setup-interrupted-list").addEventListener("click", (event) => {
    const button = event.target.closest("button[data-action]");
    if (!button) return;
    const participant = button.closest("li").dataset.participant;
    if (button.dataset.action === "resume") {
      $("setup-participant").value = participant;
      sendSetup(app, "start");
      return;
    }
    const reason = $("setup-abort-reason").value.trim();
    if (!reason && needsReason("setup_needs_reason", "abort")) {
      setupFeedback(`type why ${participant} is aborted in the reason field first`, "error");
      $("setup-abort-reason").focus();
      return;
    }
    sendSetup(app, "abort", { participant, reason });
  });
}
