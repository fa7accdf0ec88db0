// node --test tests/client/js/: the participant app's HeadsetCore (study/client/static/js/core.js)
// driven by the shared headset scripts, and the participant-side rules it keeps.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { HeadsetCore, LIKERT_MIN_SHOW_MS } from '../../../study/client/static/js/core.js';
import { loadScripts, matches } from './scripts.mjs';

const PARTICIPANT_PAUSE_MS = 1000; // between two presses of the scripted participant

/** Play one script; returns the frames each step sent. */
function play(script, core = new HeadsetCore({ mode: 'xr' })) {
  let now = 0;
  core.connection('connected', null, now);
  for (const [index, step] of script.steps.entries()) {
    const frames = [];
    if (step.presence) frames.push(...core.presenceChanged(step.presence, now).frames);
    if (step.server) frames.push(...core.receive(step.server, now).frames);
    for (const target of step.participant ?? []) {
      now += PARTICIPANT_PAUSE_MS;
      frames.push(...core.tick(now).frames);
      frames.push(...core.press(target, now, now - 80).frames);
    }
    if (step.wait_s !== undefined) {
      const end = now + step.wait_s * 1000;
      // tick as a frame loop would, every 10 ms (the app also wakes at view.wakeAt)
      while (now < end) {
        now = Math.min(end, now + 10);
        frames.push(...core.tick(now).frames);
      }
    }
    const where = `${script.name}, step ${index + 1}: sent ${JSON.stringify(frames.map((f) => [f.type, f.seq, f.step]))}`;
    assert.equal(frames.length, step.sends.length, where);
    step.sends.forEach((expected, i) => assert.ok(matches(frames[i], expected), `${where}, expected ${JSON.stringify(expected)}`));
  }
  return core;
}

for (const script of loadScripts()) {
  test(`script: ${script.name}`, () => {
    play(script);
  });
}

const scripts = Object.fromEntries(loadScripts().map((s) => [s.name.split(' ')[1], s]));
const WELCOME = loadScripts()[0].steps[0].server;

function questionnaireCore() {
  const core = new HeadsetCore({ mode: 'xr' });
  core.connection('connected', null, 0);
  core.receive(WELCOME, 0);
  const form = scripts.questionnaire.steps[1].server;
  core.receive(form, 0);
  return { core, form };
}

test('a double press answers one questionnaire item, not two', () => {
  const { core } = questionnaireCore();
  let view = core.tick(LIKERT_MIN_SHOW_MS).view;
  assert.equal(view.questionnaire.item.id, 'Q1');
  const first = LIKERT_MIN_SHOW_MS + 100;
  view = core.press({ kind: 'button', id: 'likert-Q1-4' }, first, first - 60).view;
  assert.equal(view.questionnaire.item.id, 'Q2');
  assert.equal(view.questionnaire.armed, false); // the change shows as a brief "2 of 2"
  // the second pull of a double press: down and up 150 ms after the first
  view = core.press({ kind: 'button', id: 'likert-Q2-4' }, first + 150, first + 90).view;
  assert.equal(view.questionnaire.item.id, 'Q2');
  assert.deepEqual(view.questionnaire.answers, { Q1: 4 });
  // held down through the change and released later: still not an answer
  view = core.press({ kind: 'button', id: 'likert-Q2-4' }, first + 2000, first + 100).view;
  assert.deepEqual(view.questionnaire.answers, { Q1: 4 });
  view = core.tick(first + LIKERT_MIN_SHOW_MS).view;
  assert.equal(view.questionnaire.armed, true);
  view = core.press({ kind: 'button', id: 'likert-Q2-6' }, first + 2500, first + 2400).view;
  assert.deepEqual(view.questionnaire.answers, { Q1: 4, Q2: 6 });
});

test('the last item asks to confirm or go back, and back goes one item', () => {
  const { core } = questionnaireCore();
  let t = 1000;
  const press = (id) => {
    t += 1000;
    return core.press({ kind: 'button', id }, t, t - 50);
  };
  press('likert-Q1-2');
  let result = press('likert-Q2-3');
  assert.equal(result.frames.length, 0); // nothing is sent before the confirmation
  assert.equal(result.view.questionnaire.item, null); // the confirm screen
  result = press('back');
  assert.equal(result.view.questionnaire.item.id, 'Q2');
  result = press('back');
  assert.equal(result.view.questionnaire.item.id, 'Q1');
  press('likert-Q1-5');
  press('likert-Q2-3');
  result = press('send');
  assert.deepEqual(result.frames.map((f) => [f.type, f.answers]), [['questionnaire', { Q1: 5, Q2: 3 }]]);
  assert.equal(result.view.questionnaire.acked, false); // no "Thank you" before the ack
  assert.equal(core.receive({ type: 'ack', ack: 1 }, t).view.questionnaire.acked, true);
});

test('after a server restart the questionnaire resumes at the first unanswered item', () => {
  const { core, form } = questionnaireCore();
  core.press({ kind: 'button', id: 'likert-Q1-2' }, 2000, 1900);
  const saved = JSON.parse(JSON.stringify(core)); // what the page keeps across a reload
  const again = new HeadsetCore({ mode: 'xr', saved });
  again.connection('connected', null, 0);
  again.receive({ ...WELCOME, session_id: 'immersive-xai/P007/new' }, 0);
  const view = again.receive(form, 0).view;
  assert.equal(view.questionnaire.item.id, 'Q2');
  assert.deepEqual(view.questionnaire.answers, { Q1: 2 });
});

test('a reconnect during the questionnaire keeps its screen behind the reconnect bar', () => {
  const { core } = questionnaireCore();
  const view = core.connection('reconnecting', null, 10).view;
  assert.equal(view.phase, 'reconnecting');
  assert.equal(view.behind, 'questionnaire');
  assert.equal(view.questionnaire.item.id, 'Q1');
  assert.equal(view.trial, null);
});

function freeformCore(limit = 8000) {
  const core = new HeadsetCore({ mode: 'desktop' });
  core.connection('connected', null, 0);
  core.receive(WELCOME, 0);
  core.receive({ ...scripts.freeform.steps[1].server, max_answer_bytes: limit }, 0);
  return core;
}

test('a freeform answer over the limit is not sent; the participant is told how long it is', () => {
  for (const [text, bytes] of [['a'.repeat(8001), 8001], ['中'.repeat(2667), 8001]]) {
    const core = freeformCore();
    const result = core.press({ kind: 'form', id: 'freeform', answers: { FQ1: text } }, 10);
    assert.deepEqual(result.frames, []);
    assert.match(result.view.form.problem, new RegExp(`FQ1 \\(${bytes} of 8000 bytes\\)`));
    assert.equal(result.view.form.sent, false);
  }
  const core = freeformCore();
  const ok = core.press({ kind: 'form', id: 'freeform', answers: { FQ1: '中'.repeat(2666) } }, 10);
  assert.equal(ok.frames.length, 1);
});

test('a refused answer goes back to the form; the page says Thank you only after the ack', () => {
  const core = freeformCore();
  let result = core.press({ kind: 'form', id: 'freeform', answers: { FQ1: 'x' } }, 10);
  assert.equal(result.view.form.sent, true);
  assert.equal(result.view.form.acked, false);
  result = core.receive({ type: 'error', ack: 0, code: 'frame_too_large', state: 'freeform', reply_to: null, reason: 'frame of 81195 bytes exceeds the limit of 65536' }, 20);
  assert.equal(result.view.form.sent, false);
  assert.match(result.view.form.problem, /81195 bytes/);
  result = core.press({ kind: 'form', id: 'freeform', answers: { FQ1: 'y' } }, 30);
  assert.equal(result.frames[0].seq, 1); // the unread frame did not use up its seq
  result = core.receive({ type: 'error', ack: 1, code: 'invalid_answer', state: 'freeform', reply_to: 1, reason: 'FQ1 is too long' }, 40);
  assert.equal(result.view.form.sent, false);
  result = core.press({ kind: 'form', id: 'freeform', answers: { FQ1: 'z' } }, 50);
  assert.equal(result.frames[0].seq, 2);
  assert.equal(core.receive({ type: 'done', ack: 2 }, 60).view.phase, 'done');
});

test('one phase name: the link replaces the session screen only while it is down', () => {
  const core = new HeadsetCore({ mode: 'xr' });
  assert.equal(core.view(0).phase, 'connecting');
  core.connection('connected', null, 0);
  core.receive(WELCOME, 0);
  core.receive({ type: 'paused', ack: 0, reason: 'consent', reason_code: 'consent' }, 0);
  assert.equal(core.view(0).phase, 'paused');
  assert.equal(core.connection('refused', { code: 'replaced', reason: 'a newer connection took over this session' }, 0).view.phase, 'refused');
});

test('away, the drive sends no state and the hold does not end; a 1.4 server is told nothing and the drive goes on', () => {
  const drive = scripts.trial.steps.find((s) => s.server?.type === 'drive').server;
  const step = (n, ack) => ({ ...scripts.trial.steps.find((s) => s.server?.type === 'step').server, step: n, ack });
  for (const [version, told] of [['1.5.0', true], ['1.4.0', false]]) {
    const core = new HeadsetCore({ mode: 'xr' });
    core.presenceChanged({ in_vr: true, visible: true }, 0);
    core.connection('connected', null, 0);
    const ready = core.receive({ ...WELCOME, protocol_version: version }, 0).frames.at(-1);
    assert.deepEqual(ready, told ? { type: 'ready', presence: { in_vr: true, visible: true } } : { type: 'ready' });
    core.receive(scripts.trial.steps[1].server, 0);
    core.press({ kind: 'key', id: 'a' }, 1000, 920);
    core.receive({ ...drive, ack: 1 }, 1000);
    core.receive(step(0, 2), 1010);
    // the page is hidden (the headset taken off): told, the presence goes at once
    const hidden = core.presenceChanged({ in_vr: true, visible: false }, 1020).frames;
    assert.deepEqual(hidden, told ? [{ type: 'presence', in_vr: true, visible: false }] : []);
    const later = core.tick(3000).frames;
    assert.deepEqual(later.map((f) => f.type), told ? [] : ['state']);
  }
});
