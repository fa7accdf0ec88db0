// Which screen a view shows: each screen is a function of the view (and the panels' sizes)
// returning the specs of the big panel and the trial bar (text.js Panel.draw), and whether
// the trial's scene is visible. No DOM, no three.js: node tests call them.
import { connectionScreen } from './connection.js';
import { doneScreen } from './done.js';
import { instructionsScreen } from './instructions.js';
import { likertScreen } from './likert.js';
import { pauseScreen } from './pause.js';
import { rankingScreen } from './ranking.js';
import { reconnectingBar } from './reconnecting.js';
import { trialScreen } from './trial.js';
import { formNotice } from './page.js';

const SCREENS = {
  connecting: connectionScreen,
  waiting: connectionScreen,
  refused: connectionScreen,
  paused: pauseScreen,
  demographics: formNotice,
  freeform: formNotice,
  instructions: instructionsScreen,
  trial_ready: trialScreen,
  driving: trialScreen,
  hold: trialScreen,
  ranking: rankingScreen,
  questionnaire: likertScreen,
  done: doneScreen,
  aborted: doneScreen,
};

/** {big, bar, scene}: the specs of the two panels (null: hidden) and whether the scene shows. */
export function screenFor(view, ctx) {
  let shown;
  if (view.phase === 'reconnecting') {
    // the session's own screen stays, under the reconnect bar; its buttons wait
    const under = view.behind ? (SCREENS[view.behind] ?? (() => ({})))({ ...view, phase: view.behind }, ctx) : {};
    const bar = reconnectingBar(view, ctx);
    shown = { big: bar.big ?? (under.big ? { ...under.big, buttons: [] } : null), bar: bar.bar ?? null, scene: Boolean(under.scene) };
  } else {
    shown = (SCREENS[view.phase] ?? (() => ({})))(view, ctx);
  }
  return { big: shown.big ?? null, bar: shown.bar ?? null, scene: Boolean(shown.scene && view.trial) };
}

/** Whether the screen animates (dots): redraw it now and then even without a new view. */
export function animates(view) {
  return ['connecting', 'waiting', 'refused', 'reconnecting', 'paused'].includes(view.phase) || Boolean(view.questionnaire?.sent);
}
