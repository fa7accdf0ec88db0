// Connecting, waiting for the experimenter, refused: the screens of a link without a session.
import { REFUSAL_WORDS } from '../link.js';

const TEXT = {
  connecting: ['Connecting', 'Connecting to the study server\u2026'],
  waiting: ['Please wait', 'Waiting for the experimenter to start the session.'],
};

export function connectionScreen(view, ctx) {
  if (view.phase !== 'refused') {
    const [title, body] = TEXT[view.phase];
    return { big: { kicker: 'xvr study', title, body, footer: ctx.dots } };
  }
  const r = view.refusal ?? {};
  if (r.code === 'replaced') {
    // Not an alarm for the participant: the session goes on in the other window.
    return { big: { kicker: 'Taken over', title: 'Another window took over this session', body: 'The study goes on there. Close this page, or reload it to take the session back.', bodySize: 30 } };
  }
  const footer = r.code === 'device_busy' ? `Trying again every 2 s ${ctx.dots}` : 'Reload the page once the cause is fixed.';
  return { big: { kicker: `refused: ${r.code ?? ''}`, kickerColor: '#f87171', title: 'The server did not accept this headset', body: `${REFUSAL_WORDS[r.code] ?? ''}\n\nServer: ${r.reason ?? ''}`, bodySize: 30, footer } };
}
