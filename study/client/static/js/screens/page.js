// The 2-D page beside the scene: the status line, Enter VR (xr mode) and the typed forms
// (both modes). Pure: `pageFor` says what shows; app.js puts it into the DOM.
import { REFUSAL_WORDS } from '../link.js';

const FORMS = new Set(['demographics', 'freeform']);

/** The big panel in VR while a typed form waits on the 2-D page. */
export function formNotice() {
  return { big: { kicker: 'Please take off the headset', title: 'A short form on the screen', body: 'The next questions need typing. They are on the page in the browser; afterwards, enter VR again.' } };
}

/** {status, problem, showEnter, showForm, showPage}: the 2-D page for `view`, in or out of VR. */
export function pageFor(view, inXR) {
  const phase = view.phase;
  const form = FORMS.has(phase) ? view.form : null;
  const showForm = Boolean(form && !form.sent);
  const ended = phase === 'done' || phase === 'aborted' || phase === 'refused';
  const showEnter = view.mode === 'xr' && !inXR && !showForm && !ended;
  return { status: statusText(view), problem: showForm ? form.problem : '', showEnter, showForm, showPage: showForm || showEnter || Boolean(form) || (view.mode === 'xr' && !inXR) };
}

const PAUSED_TEXT = {
  consent: () => 'Waiting for the experimenter to confirm consent.',
  away: (mode) => (mode === 'xr' ? 'The trial waits for you. Put on the headset and press Enter VR: the drive starts again from the beginning.' : 'The trial waits for you: the drive starts again from the beginning.'),
};

function statusText(view) {
  const phase = view.phase;
  if (phase === 'refused') {
    const r = view.refusal ?? {};
    if (r.code === 'replaced') return 'Another window took over this session. Close this page, or reload it to take the session back.';
    return `Refused (${r.code}): ${REFUSAL_WORDS[r.code] ?? r.reason ?? ''}`;
  }
  if (FORMS.has(phase) && view.form) {
    if (!view.form.sent) return '';
    return view.form.acked ? (view.mode === 'xr' ? 'Thank you. Put the headset on again and press Enter VR.' : 'Thank you.') : 'Sending your answers\u2026';
  }
  const texts = {
    connecting: 'Connecting to the study server\u2026',
    reconnecting: 'Reconnecting to the study server\u2026',
    waiting: 'Waiting for the experimenter to start the session.',
    paused: PAUSED_TEXT[view.pause?.reason_code]?.(view.mode) ?? `Paused: ${view.pause?.reason ?? ''}`,
    done: 'The study is complete. Thank you! Please take off the headset.',
    aborted: `The session was ended. ${view.endReason}`,
  };
  return texts[phase] ?? (view.mode === 'xr' ? 'Put on the headset and press Enter VR.' : '');
}
