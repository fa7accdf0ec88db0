// node --test tests/client/js/: what the desktop's keys press and when a press registered
// (study/client/static/js/presses.js), with the core answering.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { keyTarget, pressProgress, registered } from '../../../study/client/static/js/presses.js';
import { HeadsetCore } from '../../../study/client/static/js/core.js';
import { loadScripts } from './scripts.mjs';

test('each shortcut key names the input it stands for; other keys press nothing', () => {
  assert.deepEqual(keyTarget(' '), { kind: 'key', id: 'a' });
  assert.deepEqual(keyTarget('A'), { kind: 'key', id: 'a' });
  assert.deepEqual(keyTarget('Backspace'), { kind: 'key', id: 'b' });
  assert.deepEqual(keyTarget('r'), { kind: 'key', id: 'b' });
  assert.deepEqual(keyTarget('Enter'), { kind: 'key', id: 'confirm' });
  assert.deepEqual(keyTarget('7'), { kind: 'key', id: 'digit', value: 7 });
  for (const key of ['0', 'b', 'Escape', 'Tab', '12']) assert.equal(keyTarget(key), null);
});

test('a press registers when it sends something or changes what a press can change', () => {
  const core = new HeadsetCore({ mode: 'desktop' });
  core.connection('connected', null, 0);
  const script = loadScripts()[0];
  core.receive(script.steps[0].server, 0);
  const before = pressProgress(core.receive(script.steps[1].server, 0).view); // trial ready
  let result = core.press({ kind: 'key', id: 'b' }, 10); // B before the ranking does nothing
  assert.equal(registered(before, result), false);
  result = core.press({ kind: 'key', id: 'a' }, 20); // A sends a_press
  assert.equal(registered(before, result), true);
  assert.equal(registered(pressProgress(result.view), core.press(null, 30)), false); // a press at nothing
});

/** Play the first shared script up to its ranking; returns the time reached. */
function toRanking(core) {
  let now = 0;
  core.connection('connected', null, now);
  for (const step of loadScripts()[0].steps) {
    if (step.participant?.some((target) => target.kind === 'object')) return now;
    if (step.server) core.receive(step.server, now);
    for (const target of step.participant ?? []) core.press(target, (now += 1000), now - 80);
    for (const end = now + (step.wait_s ?? 0) * 1000; now < end; ) core.tick((now = Math.min(end, now + 10)));
  }
  throw new Error('the script has no ranking');
}

test('ranking an object registers (it sends nothing, and the view holds the trial the press changes)', () => {
  const core = new HeadsetCore({ mode: 'xr' });
  let now = toRanking(core);
  let view = core.tick((now += 10)).view;
  assert.equal(view.phase, 'ranking');
  const [first] = view.trial.objectIds;
  for (const expected of [true, false]) { // the same object twice: the second press changes nothing
    const before = pressProgress(view);
    const result = core.press({ kind: 'object', id: first }, (now += 1000), now - 80);
    assert.deepEqual([result.frames.length, registered(before, result)], [0, expected]);
    view = result.view;
  }
  assert.deepEqual(view.trial.ranking, [first]);
});
