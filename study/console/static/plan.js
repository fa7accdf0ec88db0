// The participant's plan as the console reads it: trial ids (the protocol's "T1" in training,
// "B2-T07" in the study, study.sansio.plan.trial_id) and each trial's place in the session.

/** The trial's number in its block ("B2-T07" -> 7, "T1" -> 1), or null. */
export function trialNumber(trialId) {
  const match = /T(\d+)$/.exec(trialId || "");
  return match ? Number(match[1]) : null;
}

/** The study block of a trial id ("B2-T07" -> 2; training and unknown ids: null). */
export function trialBlock(trialId) {
  const match = /^B(\d+)-T\d+$/.exec(trialId || "");
  return match ? Number(match[1]) : null;
}

/** Whether the id is a training trial's ("T1"; study trials are "B1-T01"). */
export function isTrainingTrial(trialId) {
  return /^T\d+$/.test(trialId || "");
}

/** Every trial id's place in the session (1-based, training first, then the blocks in order). */
export function trialPositions(session) {
  const positions = new Map();
  const training = (session && session.training) || [];
  training.forEach((_, i) => positions.set(`T${i + 1}`, i + 1));
  let place = training.length;
  for (const block of (session && session.order) || []) {
    (block.scenarios || []).forEach((_, i) => {
      place += 1;
      positions.set(`B${block.block}-T${String(i + 1).padStart(2, "0")}`, place);
    });
  }
  return positions;
}

/** Trials in the whole session (training and study), or null before the plan is known. */
export function trialsTotal(session) {
  const order = (session && session.order) || [];
  const total = ((session && session.training) || []).length + order.reduce((n, b) => n + ((b.scenarios || []).length), 0);
  return total || null;
}
