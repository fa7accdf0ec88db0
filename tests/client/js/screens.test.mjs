// node --test tests/client/js/: the screens (study/client/static/js/screens/) as functions
// of the core's view: what each shows, in the words of the mode it is shown in.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { HeadsetCore } from '../../../study/client/static/js/core.js';
import { screenFor } from '../../../study/client/static/js/screens/index.js';
import { pageFor } from '../../../study/client/static/js/screens/page.js';
import { loadScripts } from './scripts.mjs';

const CTX = { big: { W: 1120, H: 700 }, bar: { W: 770, H: 294 }, dots: '...' };
const script = loadScripts()[0]; // a trial from the A press to the ranking
const message = (type) => script.steps.find((s) => s.server?.type === type).server;
const doc = loadScripts().find((s) => s.name.startsWith('the questionnaire'));

/** A core of `mode` brought to a phase by the first script's messages. */
function coreAt(mode, phase) {
  const core = new HeadsetCore({ mode });
  core.connection('connected', null, 0);
  core.receive(message('welcome'), 0);
  if (phase === 'instructions') core.receive({ type: 'instructions', ack: 0, training_trials: 2 }, 0);
  if (phase === 'questionnaire') core.receive(doc.steps[1].server, 0);
  if (phase === 'trial_ready' || phase === 'ranking') core.receive(message('trial'), 0);
  if (phase === 'ranking') {
    const t = core.trial;
    t.sub = 'ranking';
    t.ranking = t.objectIds.slice();
  }
  return core;
}

function texts(spec) {
  return [spec?.title, spec?.body, spec?.footer, ...(spec?.buttons ?? []).map((b) => b.label)].filter(Boolean).join(' | ');
}

function everyText(mode) {
  const out = [];
  for (const phase of ['instructions', 'trial_ready', 'ranking', 'questionnaire']) {
    const shown = screenFor(coreAt(mode, phase).view(5000), CTX);
    out.push(`${texts(shown.big)} | ${texts(shown.bar)}`);
  }
  return out.join(' || ');
}

test('in VR every label names a controller input, never a key', () => {
  const all = everyText('xr');
  assert.doesNotMatch(all, /Enter\)|Space|\(R\)|click|number key/i);
  assert.match(all, /trigger/);
  assert.match(all, /Start \(A\)/);
  assert.match(all, /Reset \(B\)/);
});

test('on a desktop every label names a key or the mouse, never a controller button', () => {
  const all = everyText('desktop');
  assert.doesNotMatch(all, /\((A|B)\)|trigger|controller|B or Y/);
  assert.match(all, /Confirm \(Enter\)/);
  assert.match(all, /Reset \(R\)/);
  assert.match(all, /Click/);
});

test('a tab another window took over says so, without alarming the participant', () => {
  const core = coreAt('xr', 'instructions');
  const view = core.connection('refused', { type: 'refused', code: 'replaced', reason: 'a newer connection took over this session' }, 0).view;
  const shown = screenFor(view, CTX);
  assert.equal(shown.big.title, 'Another window took over this session');
  assert.doesNotMatch(texts(shown.big), /did not accept/);
  assert.match(pageFor(view, false).status, /Another window took over/);
});

test('a reconnect during the questionnaire keeps the item on screen under the reconnect bar', () => {
  const core = coreAt('xr', 'questionnaire');
  core.receive(message('trial'), 0); // a trial shown before would be the scene behind the bar
  core.receive(doc.steps[1].server, 0);
  const view = core.connection('reconnecting', null, 5000).view;
  const shown = screenFor(view, CTX);
  assert.equal(shown.scene, false);
  assert.equal(shown.big.title, doc.steps[1].server.items[0].text);
  assert.deepEqual(shown.big.buttons, []);
  assert.match(shown.bar.title, /Reconnecting/);
});

test('a brief "Question 2 of 2" shows the change of item before its scale', () => {
  const core = coreAt('desktop', 'questionnaire');
  core.press({ kind: 'button', id: 'likert-Q1-3' }, 2000, 1900);
  let shown = screenFor(core.view(2100), CTX);
  assert.equal(shown.big.title, 'Question 2 of 2');
  assert.equal((shown.big.buttons ?? []).length, 0);
  shown = screenFor(core.tick(3000).view, CTX);
  assert.ok(shown.big.buttons.some((b) => b.id === 'likert-Q2-7'));
  assert.ok(shown.big.buttons.some((b) => b.id === 'back'));
});

test('after the study the 2-D page no longer offers Enter VR', () => {
  const core = coreAt('xr', 'instructions');
  const view = core.receive({ type: 'done', ack: 0 }, 0).view;
  const page = pageFor(view, false);
  assert.equal(page.showEnter, false);
  assert.match(page.status, /complete/);
});

test('left VR mid-drive: the page asks to enter VR again, and the trial comes back with a welcome', () => {
  const away = { type: 'paused', ack: 2, reason: 'the participant is out of VR', reason_code: 'away' };
  for (const [mode, hint] of [['xr', /Put on the headset and press Enter VR: the drive starts again/], ['desktop', /The trial waits for you/]]) {
    const core = coreAt(mode, 'trial_ready');
    core.receive(away, 0);
    const held = core.view(0);
    assert.match(pageFor(held, false).status, hint);
    assert.equal(screenFor(held, CTX).big.kicker, 'Welcome back');
    const back = core.receive({ ...message('trial'), attempt: 2 }, 0).view;
    assert.equal(back.welcomeBack, true);
    const bar = screenFor(back, CTX).bar;
    assert.equal(bar.kicker, 'Welcome back · Block 1 · trial 3 · the drive starts again');
    assert.match(bar.title, mode === 'xr' ? /^Press A/ : /^Press Space/);
    const next = core.receive({ ...message('trial'), trial_id: 'B1-T04' }, 0).view;
    assert.equal(next.welcomeBack, false); // the next trial is a trial as any
  }
  // an experimenter's pause is no away hold: the trial after it is not a welcome back
  const core = coreAt('xr', 'trial_ready');
  core.receive({ type: 'paused', ack: 0, reason: null, reason_code: 'experimenter' }, 0);
  assert.equal(core.receive({ ...message('trial'), attempt: 2 }, 0).view.welcomeBack, false);
});
