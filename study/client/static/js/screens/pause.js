// Paused: waiting for the experimenter to confirm consent, for the participant to come back
// (they left VR or hid the page during a trial), or paused by the experimenter.

export function pauseScreen(view, ctx) {
  const pause = view.pause;
  if (pause?.reason_code === 'consent') {
    return { big: { kicker: 'Welcome', title: 'Please wait for the experimenter', body: 'The experimenter will confirm your consent, then the study begins.', footer: ctx.dots } };
  }
  if (pause?.reason_code === 'away') { // shown when the page is visible again, before the trial comes back
    return { big: { kicker: 'Welcome back', title: 'The trial waits for you', body: 'It starts again from the beginning in a moment.', footer: ctx.dots } };
  }
  return { big: { kicker: 'Paused', title: 'The study is paused', body: pause?.reason ? `Reason: ${pause.reason}` : 'The experimenter paused the session.', footer: ctx.dots }, scene: true };
}
