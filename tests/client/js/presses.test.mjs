// node --test tests/client/js/: what the desktop's keys press and when a press registered
// (study/client/static/js/presses.js), with the core answering.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { keyTarget, registered } from '../../../study/client/static/js/presses.js';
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
  let view = core.receive(script.steps[1].server, 0).view; // trial ready
  let result = core.press({ kind: 'key', id: 'b' }, 10); // B before the ranking does nothing
  assert.equal(registered(view, result), false);
  result = core.press({ kind: 'key', id: 'a' }, 20); // A sends a_press
  assert.equal(registered(view, result), true);
  view = result.view;
  assert.equal(registered(view, core.press(null, 30)), false); // a press at nothing
});
