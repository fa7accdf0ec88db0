// The questionnaire, one item at a time: a brief "Question 2 of 8" before its scale can be
// pressed, Back to the item before, and a last screen that sends or goes back.
import { words } from './words.js';

export function likertScreen(view, ctx) {
  const q = view.questionnaire;
  if (!q) return {};
  const { W, H } = ctx.big;
  const kicker = `Questionnaire \u00b7 block ${q.form.block}`;
  if (q.sent) {
    return { big: { kicker, title: q.acked ? 'Thank you' : 'Sending\u2026', body: q.acked ? 'Your answers are recorded.' : 'Your answers are on their way to the study server.', footer: ctx.dots } };
  }
  const back = q.index > 0 ? [{ id: 'back', label: 'Back', x: 48, y: H - 48 - 80, w: 200, h: 80, size: 32 }] : [];
  if (!q.item) {
    const summary = q.form.items.map((item, i) => `${i + 1}: ${q.answers[item.id]}`).join('   ');
    return {
      big: {
        kicker,
        title: `All ${q.total} answered. Send them?`,
        titleSize: 46,
        body: `${summary}\n${q.problem || 'Back goes to the last question.'}`,
        buttons: q.armed ? [...back, { id: 'send', label: 'Send answers', x: W - 48 - 360, y: H - 48 - 96, w: 360, h: 96, style: 'primary' }] : [],
      },
    };
  }
  const heading = `${kicker} \u00b7 ${q.index + 1} of ${q.total}`;
  if (!q.armed) {
    // The change of item made visible; presses wait until the scale is shown.
    return { big: { kicker: heading, title: `Question ${q.index + 1} of ${q.total}`, titleSize: 64, body: q.item.text } };
  }
  const labels = new Map((q.form.scale.labels ?? []).map((l) => [l.value, l.text]));
  const { min, max } = q.form.scale;
  const gap = 12;
  const bw = (W - 96 - gap * (max - min)) / (max - min + 1);
  const buttons = [];
  for (let v = min; v <= max; v += 1) {
    const chosen = q.answers[q.item.id] === v;
    buttons.push({ id: `likert-${q.item.id}-${v}`, label: String(v), sub: labels.get(v) ?? '', x: 48 + (v - min) * (bw + gap), y: H - 48 - 96 - 40 - 150, w: bw, h: 150, size: 52, style: chosen ? 'selected' : undefined });
  }
  return { big: { kicker: heading, title: q.item.text, titleSize: 46, buttons: [...buttons, ...back], footer: back.length ? null : words(view.mode).likertHint } };
}
