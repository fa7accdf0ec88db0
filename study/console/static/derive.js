// What the page shows that is computed from the folded view (fold.js): the trial counter and the
// expected end, the mean tau per condition, the summary, the phase steps. Pure.

import { FINAL_PHASES } from "./fold.js";
import { trialsTotal } from "./plan.js";

/** Trial x of N, trials done, mean time per trial, elapsed and the expected end.
 *
 * The mean is the time from the first trial shown to the last trial ended (ranked or skipped)
 * over the trials ended in between, questionnaires and pauses included; the expected end is the
 * last trial's end plus that mean for each trial not yet done. Times are the session clock,
 * turned into Unix seconds with the offset of the last event's arrival (`at`). */
export function progress(view) {
  const p = view.pace;
  const position = p.current != null ? view.positions.get(p.current) ?? null : null;
  let done = 0;
  if (position != null) done = p.ended.has(p.current) ? position : position - 1;
  const ends = [...p.ended.values()];
  const lastEnd = ends.length ? Math.max(...ends) : null;
  const mean = ends.length && p.firstShownT != null ? (lastEnd - p.firstShownT) / ends.length : null;
  const total = trialsTotal(view.session);
  const endT = mean != null && total != null ? lastEnd + Math.max(total - done, 0) * mean : null;
  const offset = view.lastReceivedAt != null && view.lastT != null ? view.lastReceivedAt - view.lastT : null;
  const started = !(view.lastT == null || (p.beganT == null && p.current == null));
  return {
    trial: position,
    trial_id: p.current,
    trials_total: total,
    trials_done: done,
    mean_trial_s: mean,
    // since demographics began; for a session whose start nobody saw, its whole session clock
    elapsed_s: started ? view.lastT - (p.beganT ?? 0) : null,
    expected_end_at: endT != null && offset != null ? endT + offset : null,
    at: view.lastReceivedAt,
  };
}

/** Study rankings (no training) with a condition: what tau and the summary count. */
function studyRankings(view) {
  return [...view.rankings.values()].filter((r) => !r.training && r.condition != null);
}

/** The conditions in block order. */
export function conditionNames(view) {
  return ((view.session && view.session.order) || []).map((b) => b.condition);
}

/** Mean of the finite taus of the last attempt of every study trial, per condition. */
export function meanTauByCondition(view) {
  const groups = new Map(conditionNames(view).map((name) => [name, []]));
  for (const r of studyRankings(view)) {
    if (!groups.has(r.condition)) groups.set(r.condition, []);
    if (r.tau != null && Number.isFinite(r.tau)) groups.get(r.condition).push(r.tau);
  }
  return [...groups.entries()].map(([name, taus]) => ({
    name, n: taus.length, mean: taus.length ? taus.reduce((a, b) => a + b, 0) / taus.length : null,
  }));
}

/** The summary of an ended session (the server sends none; docs/console.md, Decisions). */
export function summary(view) {
  const order = (view.session && view.session.order) || [];
  const endsAttempt = new Set((view.controls && view.controls.ends_attempt) || []);
  const controls = view.log.filter((e) => e.kind === "control" && e.ok !== false && endsAttempt.has(e.action) && e.trial_id);
  const end = view.endT ?? view.lastT;
  return {
    status: view.phase.phase,
    trials_done: studyRankings(view).length,
    trials_total: order.reduce((n, b) => n + ((b.scenarios && b.scenarios.length) || 0), 0) || null,
    aborted_attempts: controls.length + view.interrupted,
    duration_s: view.firstT != null && end != null ? end - view.firstT : null,
    block_durations: [...view.blockTimes.entries()].sort((a, b) => a[0] - b[0])
      .map(([block, times]) => ({ block, condition: times.condition, duration_s: times.end - times.start })),
    data_path: view.session && view.session.data_path,
  };
}

/** The phase bar's steps: [key, label] from Consent to Done, one per block. */
export function phaseSteps(view) {
  const blocks = (view.session && view.session.order) || [];
  const steps = [["consent", "Consent"], ["demographics", "Demographics"], ["instructions", "Instructions"], ["training", "Training"]];
  blocks.forEach((b, i) => steps.push([`block${i + 1}`, `Block ${i + 1} · ${b.condition}`]));
  steps.push(["freeform", "Freeform"], ["done", "Done"]);
  return steps;
}

function stepKey(phase, block) {
  if (["trial", "block", "questionnaire"].includes(phase) && block) return `block${block}`;
  if (phase === "setup" || phase === "waiting") return "consent";
  return phase;
}

/** Each step's state: "done", "current", "missing" (consent passed unconfirmed), "stopped"
 * (where an aborted session stopped; its last step then reads "Aborted"), or "" (not reached). */
export function stepStates(view) {
  const steps = phaseSteps(view);
  const aborted = view.phase.phase === "aborted";
  const where = aborted ? lastPlace(view) : stepKey(view.phase.phase, view.phase.block);
  const index = steps.findIndex(([k]) => k === where);
  return steps.map(([key, label], i) => {
    let state = i === index ? (aborted ? "stopped" : "current") : i < index ? "done" : "";
    if (key === "consent" && i < index && !view.consent) state = "missing";
    if (aborted && key === "done") return { key, label: "Aborted", state: "stopped" };
    return { key, label, state };
  });
}

// Where an aborted session was when it stopped: the last step its phase events reached.
function lastPlace(view) {
  const milestones = view.log.filter((e) => e.kind === "phase" && !FINAL_PHASES.has(e.phase));
  const last = milestones[milestones.length - 1];
  if (!last) return "consent";
  if (typeof last.trial_id === "string") return last.block ? `block${last.block}` : "training";
  return stepKey(last.phase, last.block);
}
