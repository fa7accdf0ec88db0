// The end of a session: done or aborted, with the button for the next participant.

export function doneScreen(view, ctx) {
  const { W, H } = ctx.big;
  const next = [{ id: 'next', label: 'Next participant', x: W - 48 - 400, y: H - 48 - 96, w: 400, h: 96 }];
  if (view.phase === 'done') return { big: { kicker: 'Finished', title: 'Thank you!', body: 'The study is complete. Please take off the headset.', buttons: next } };
  return { big: { kicker: 'Ended', title: 'The session was ended', body: view.endReason ? `Reason: ${view.endReason}` : 'The experimenter ended the session.', buttons: next } };
}
