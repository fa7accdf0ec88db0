// The instructions, in the words of the participant's input.
import { words } from './words.js';

export function instructionsScreen(view, ctx) {
  const w = words(view.mode);
  const choose = view.mode === 'xr' ? 'point with the controller at the five objects and pull the trigger on each' : 'click the five objects';
  const body =
    'A robot drives towards the green ring for 3 seconds, then stops. ' +
    `Afterwards, ${choose} in order of how much each influenced the robot\u2019s path, most important first. ` +
    `Numbers 1-5 appear on them; ${w.resetHint}, then confirm.\n` +
    `You begin with ${view.trainingTrials ?? 2} training trials.`;
  const sent = view.instructionsSent;
  const { W, H } = ctx.big;
  return {
    big: {
      kicker: 'Instructions',
      title: 'Rank what mattered to the robot',
      body,
      bodySize: 30,
      buttons: sent ? [] : [{ id: 'next', label: w.continue, x: W - 48 - 380, y: H - 48 - 96, w: 380, h: 96, style: 'primary' }],
      footer: sent ? 'Loading the first trial\u2026' : null,
    },
  };
}
