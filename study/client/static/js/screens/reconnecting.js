// Reconnecting: a bar over the screen the session was on (the trial's scene, or the
// questionnaire item), or a panel of its own when there was none.

export function reconnectingBar(view, ctx) {
  if (!view.behind) return { big: { kicker: 'xvr study', title: 'Reconnecting', body: 'The connection to the study server was lost. Reconnecting by itself; please wait.', footer: ctx.dots } };
  return { bar: { title: 'Reconnecting\u2026', titleSize: 44, body: 'The study continues by itself.', bodySize: 28, footer: ctx.dots } };
}
