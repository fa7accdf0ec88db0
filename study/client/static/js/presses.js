// What a key presses and whether a press registered, as pure functions of the view (no DOM):
// the desktop's keys become the core's targets here, and the controllers pulse only on a
// press that did something.

/** The desktop's keys: Space or A is the A button, Backspace or R the B button, Enter confirms. */
const KEYS = Object.freeze({ ' ': 'a', a: 'a', A: 'a', Backspace: 'b', r: 'b', R: 'b', Enter: 'confirm' });

/** The core's target for the key `key` (a KeyboardEvent's `key`), or null for a key that presses nothing. */
export function keyTarget(key) {
  if (/^[1-9]$/.test(key)) return { kind: 'key', id: 'digit', value: Number(key) };
  return KEYS[key] ? { kind: 'key', id: KEYS[key] } : null;
}

/** What a press can change in `view`, as one string: a press that changed it did something. */
export function pressProgress(view) {
  const t = view?.trial;
  const q = view?.questionnaire;
  return [view?.phase, view?.instructionsSent, t?.ranking?.length, t?.revisions, t?.rankingSent, q?.index, q?.sent, JSON.stringify(q?.answers ?? null)].join('|');
}

/**
 * Whether a press registered: `before` is pressProgress of the view before it (taken then:
 * a view holds the live trial, which the press changes in place), `result` the core's
 * answer to it. It did if it sent something or changed what a press can change.
 */
export function registered(before, result) {
  return result.frames.length > 0 || pressProgress(result.view) !== before;
}
