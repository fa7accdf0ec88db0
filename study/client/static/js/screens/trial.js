// A trial before and during the drive: the start bar, then the scene alone (drive and hold).
import { words } from './words.js';

export function trialLabel(message) {
  return message.phase === 'training' ? `Training ${message.trial_index}` : `Block ${message.block} \u00b7 trial ${message.trial_in_block}`;
}

export function trialScreen(view, ctx) {
  const t = view.trial;
  if (!t) return {};
  if (view.phase !== 'trial_ready') return { scene: true }; // driving, hold: nothing covers the scene
  const w = words(view.mode);
  const { W, H } = ctx.bar;
  return {
    scene: true,
    bar: {
      // back after leaving VR (or hiding the page) during the drive: the drive starts over
      kicker: view.welcomeBack ? `Welcome back \u00b7 ${trialLabel(t.message)} \u00b7 the drive starts again` : trialLabel(t.message),
      title: t.starting ? 'Starting\u2026' : w.startTitle,
      titleSize: 40,
      buttons: t.starting ? [] : [{ id: 'start', label: w.start, x: W - 40 - 280, y: H - 40 - 88, w: 280, h: 88, style: 'primary' }],
    },
  };
}
