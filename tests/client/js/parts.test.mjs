// node --test tests/client/js/: the pure parts HeadsetCore routes to, each on its own: the
// Likert questionnaire (questionnaire.js), the 2-D page forms (pageform.js) and one trial's
// protocol state (trialstate.js). core.test.mjs plays the same rules through the core.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { LIKERT_MIN_SHOW_MS, Questionnaire } from '../../../study/client/static/js/questionnaire.js';
import { PageForm, tooLong } from '../../../study/client/static/js/pageform.js';
import { Trial } from '../../../study/client/static/js/trialstate.js';
import { loadScripts } from './scripts.mjs';

const FORM = {
  type: 'questionnaire_form',
  block: 1,
  scale: { min: 1, max: 7 },
  items: [{ id: 'Q1' }, { id: 'Q2' }, { id: 'Q3' }],
};

test('a questionnaire resumes at the first unanswered item and ignores answers to items it does not ask', () => {
  const q = new Questionnaire(FORM, { Q1: 3, QX: 5, Q2: 'a' }, false, 0);
  assert.equal(q.index, 1);
  assert.deepEqual(q.answers, { Q1: 3 });
  assert.equal(new Questionnaire(FORM, { Q1: 1, Q2: 2, Q3: 3 }, false, 0).index, 3); // the confirm screen
});

test('a questionnaire press counts only when it went down after the item stood its minimum time', () => {
  const q = new Questionnaire(FORM, null, false, 0);
  assert.equal(q.view(false, 0).armed, false);
  assert.deepEqual(q.press({ kind: 'key', id: 'digit', value: 4 }, 700, LIKERT_MIN_SHOW_MS - 1), { answered: false, send: null });
  assert.equal(q.tick(LIKERT_MIN_SHOW_MS - 1), false);
  assert.equal(q.tick(LIKERT_MIN_SHOW_MS), true); // the buttons appear once
  assert.equal(q.tick(LIKERT_MIN_SHOW_MS + 1), false);
  assert.equal(q.press({ kind: 'key', id: 'digit', value: 4 }, 700, LIKERT_MIN_SHOW_MS).answered, true);
  assert.equal(q.view(false, 700).item.id, 'Q2');
  // out of the scale, or a button of another item: nothing
  assert.equal(q.press({ kind: 'key', id: 'digit', value: 8 }, 2000, 1900).answered, false);
  assert.equal(q.press({ kind: 'button', id: 'likert-Q1-5' }, 2000, 1900).answered, false);
  assert.equal(q.press({ kind: 'key', id: 'b' }, 2000, 1900).answered, false); // B goes back
  assert.equal(q.index, 0);
  assert.equal(q.press({ kind: 'button', id: 'likert-Q1-6' }, 3000, 2900).answered, true);
  assert.equal(q.press({ kind: 'button', id: 'likert-Q2-2' }, 4000, 3900).answered, true);
  assert.equal(q.press({ kind: 'button', id: 'send' }, 5000, 4900).send, null); // not on the last item yet
  q.press({ kind: 'button', id: 'likert-Q3-7' }, 5000, 4900);
  const { send } = q.press({ kind: 'button', id: 'confirm' }, 6000, 5900);
  assert.deepEqual(send, { type: 'questionnaire', block: 1, answers: { Q1: 6, Q2: 2, Q3: 7 } });
  assert.equal(q.press({ kind: 'button', id: 'confirm' }, 7000, 6900).send, null); // once
  assert.equal(q.view(false, 7000).acked, false);
  assert.equal(q.view(true, 7000).acked, true);
  q.refused('Q3 is out of range');
  assert.equal(q.view(true, 7000).problem, 'Not accepted: Q3 is out of range');
  assert.notEqual(q.press({ kind: 'button', id: 'send' }, 8000, 7900).send, null);
});

test('a freeform answer is measured in the bytes of its frame, a demographics form not at all', () => {
  assert.equal(tooLong({ FQ1: 'abc' }, 3), '');
  assert.equal(tooLong({ FQ1: 'abcd' }, 3), 'Too long: FQ1 (4 of 3 bytes). Please shorten it.');
  assert.equal(tooLong({ FQ1: '中' }, 2), 'Too long: FQ1 (3 of 2 bytes). Please shorten it.');
  assert.equal(tooLong({ FQ1: 'a\nb' }, 3), 'Too long: FQ1 (4 of 3 bytes). Please shorten it.'); // a line break counts 2
  assert.equal(tooLong({ FQ1: 'x'.repeat(10 ** 5) }, undefined), ''); // a server that sets no limit
  const freeform = new PageForm('freeform', { max_answer_bytes: 3 }, false);
  assert.equal(freeform.submit({ FQ1: 'abcd' }), null);
  assert.match(freeform.view(false).problem, /FQ1 \(4 of 3 bytes\)/);
  assert.deepEqual(freeform.submit({ FQ1: 'abc' }), { type: 'freeform', answers: { FQ1: 'abc' } });
  assert.equal(freeform.submit({ FQ1: 'abc' }), null); // once
  assert.deepEqual(freeform.view(true), { kind: 'freeform', message: { max_answer_bytes: 3 }, sent: true, problem: '', acked: true });
  const demographics = new PageForm('demographics', { max_answer_bytes: 1 }, false);
  assert.deepEqual(demographics.submit({ age: 30 }), { type: 'demographics', answers: { age: 30 } });
});

test('a trial: the drive sends the states as the steps come, the hold follows the halt, then the ranking', () => {
  const script = loadScripts()[0];
  const welcome = script.steps[0].server;
  const message = script.steps.find((s) => s.server?.type === 'trial').server;
  let seq = 0;
  const trial = new Trial(message, welcome, 1, (event) => ({ ...event, seq: (seq += 1) }));
  assert.equal(trial.sub, 'trial_ready');
  const frames = [];
  trial.pressA(0, false, frames);
  trial.pressA(10, true, frames); // an a_press already queued: not again
  assert.deepEqual(frames.map((f) => f.type), ['a_press']);
  const start = message.scenario.start;
  trial.drive({ next_step: 0, pose: start }, 100, false, frames);
  assert.equal(trial.sub, 'driving');
  assert.equal(frames.at(-1).type, 'state');
  assert.equal(frames.at(-1).distances.length, welcome.lidar_rays);
  assert.equal(trial.step({ step: 0, velocity: { v: 0.5, omega: 0 } }, 130), 30); // the round trip
  assert.equal(trial.step({ step: 0, velocity: { v: 0.5, omega: 0 } }, 140), null); // a resent reply
  assert.equal(trial.wakeAt(), 100 + trial.segMs);
  trial.advance(100 + trial.segMs, frames);
  assert.deepEqual([frames.at(-1).type, frames.at(-1).step], ['state', 1]);
  trial.halt({ hold_s: 0.5, pose: { x: start.x + 1, y: start.y, yaw: start.yaw } }, 200);
  assert.equal(trial.known, trial.steps); // the rest of the path stands where the server halted it
  const holdFrom = Math.max(trial.sentAt + trial.segMs, 200);
  assert.equal(trial.advance(holdFrom, frames), true);
  assert.equal(trial.sub, 'hold');
  assert.equal(trial.advance(holdFrom + 500, frames), true);
  assert.equal(trial.sub, 'ranking');
  for (const id of [...trial.objectIds, trial.objectIds[0], 'not-an-object']) trial.rankObject(id);
  assert.deepEqual(trial.ranking, trial.objectIds);
  trial.resetRanking();
  assert.equal(trial.revisions, 1);
  for (const id of trial.objectIds) trial.rankObject(id);
  trial.confirmRanking(holdFrom + 2500, frames);
  assert.deepEqual([frames.at(-1).type, frames.at(-1).revisions, frames.at(-1).response_time_s], ['ranking', 1, 2]);
  // too early for the server's hold: the same ranking again once the hold is over
  trial.rankingRefused({ reply_to: frames.at(-1).seq, code: 'too_early' }, 5000);
  assert.equal(trial.wakeAt(), 5500);
  trial.advance(5500, frames);
  assert.equal(frames.at(-1).type, 'ranking');
  trial.rankingRefused({ reply_to: frames.at(-1).seq, code: 'invalid_ranking', reason: 'not a permutation' }, 6000);
  assert.equal(trial.rankingSent, false);
  assert.equal(trial.notice, 'Not accepted: not a permutation');
});
