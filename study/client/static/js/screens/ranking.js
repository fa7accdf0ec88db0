// The ranking: the objects are pointed at in order; reset and confirm on the bar.
import { words } from './words.js';

export function rankingScreen(view, ctx) {
  const t = view.trial;
  if (!t) return {};
  const w = words(view.mode);
  const n = t.ranking.length;
  const total = t.objectIds.length;
  const { W, H } = ctx.bar;
  const buttons = [];
  if (!t.rankingSent) {
    const y = H - 40 - 88;
    if (n > 0) buttons.push({ id: 'reset', label: w.reset, x: W - 40 - 260 - 20 - 230, y, w: 230, h: 88 });
    if (n === total) buttons.push({ id: 'confirm', label: w.confirm, x: W - 40 - 260, y, w: 260, h: 88, size: 32, style: 'primary' });
  }
  let title;
  if (t.rankingSent) title = 'Ranking sent.';
  else if (n === total) title = 'All ranked. Confirm or reset.';
  else title = w.rankAt(n + 1, total);
  return { scene: true, bar: { kicker: 'Ranking', title, titleSize: 34, footer: t.rankingSent ? '' : t.notice, buttons } };
}
