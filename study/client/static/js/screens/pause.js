// Paused: waiting for the experimenter to confirm consent, or paused by them.

export function pauseScreen(view, ctx) {
  const pause = view.pause;
  if (pause?.reason_code === 'consent') {
    return { big: { kicker: 'Welcome', title: 'Please wait for the experimenter', body: 'The experimenter will confirm your consent, then the study begins.', footer: ctx.dots } };
  }
  return { big: { kicker: 'Paused', title: 'The study is paused', body: pause?.reason ? `Reason: ${pause.reason}` : 'The experimenter paused the session.', footer: ctx.dots }, scene: true };
}
