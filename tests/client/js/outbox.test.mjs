// node --test tests/client/js/: the outbox's seq/ack rules (protocol 1.3.0 rule 1).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { Outbox, Samples } from '../../../study/client/static/js/outbox.js';

test('events get consecutive seqs and an ack drops what it covers', () => {
  const box = new Outbox();
  assert.equal(box.emit({ type: 'a' }).seq, 1);
  assert.equal(box.emit({ type: 'b' }).seq, 2);
  assert.equal(box.emit({ type: 'c' }).seq, 3);
  box.acknowledge(2);
  assert.deepEqual(box.events.map((e) => e.seq), [3]);
  assert.equal(box.emit({ type: 'd' }).seq, 4);
  box.acknowledge(1); // an older ack changes nothing
  assert.deepEqual(box.events.map((e) => e.seq), [3, 4]);
});

test('a resumed welcome resends seq > ack in order and numbers on after them', () => {
  const box = new Outbox({ sessionId: 's1', acked: 0, nextSeq: 1, events: [] });
  for (const type of ['a', 'b', 'c', 'd']) box.emit({ type });
  const resend = box.welcome({ ack: 2, resumed: true, session_id: 's1' });
  assert.deepEqual(resend.map((e) => [e.seq, e.type]), [[3, 'c'], [4, 'd']]);
  assert.equal(box.emit({ type: 'e' }).seq, 5);
});

test('a fresh welcome discards the old outbox and numbers from ack + 1', () => {
  const box = new Outbox({ sessionId: 'old', acked: 5, nextSeq: 8, events: [{ type: 'x', seq: 6 }, { type: 'y', seq: 7 }] });
  const resend = box.welcome({ ack: 0, resumed: false, session_id: 'new', session_secret: 'k' });
  assert.deepEqual(resend, []);
  assert.equal(box.sessionId, 'new');
  assert.equal(box.sessionSecret, 'k');
  assert.equal(new Outbox(JSON.parse(JSON.stringify(box))).sessionSecret, 'k'); // kept on reload
  assert.equal(box.emit({ type: 'a' }).seq, 1);
  // a restarted server that continues a recorded session: numbering follows its ack
  const again = box.welcome({ ack: 41, resumed: false, session_id: 'newer' });
  assert.deepEqual(again, []);
  assert.equal(box.emit({ type: 'b' }).seq, 42);
});

test('the outbox survives a reload through JSON', () => {
  const box = new Outbox();
  box.sessionId = 's';
  box.emit({ type: 'a', trial_id: 'T1' });
  const restored = new Outbox(JSON.parse(JSON.stringify(box)));
  assert.ok(restored.pending('a', { trial_id: 'T1' }));
  assert.ok(!restored.pending('a', { trial_id: 'T2' }));
  assert.equal(restored.emit({ type: 'b' }).seq, 2);
});

test('samples give the nearest-rank median and p99', () => {
  const s = new Samples(1000);
  for (let i = 1; i <= 100; i += 1) s.add(i);
  assert.deepEqual(s.summary(), { median: 50, p99: 99, n: 100 });
  assert.deepEqual(new Samples(4).summary(), { median: null, p99: null, n: 0 });
});
