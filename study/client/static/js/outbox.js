// The headset's outbox (protocol section 4 and rule 1 of 1.3.0): every event gets the next
// seq and stays until an ack covers it; after any welcome the next seq is welcome.ack + 1.
// Pure module: the app persists `toJSON()` so a reload resumes the same session.

export class Outbox {
  constructor(saved = null) {
    this.sessionId = saved?.sessionId ?? null;
    // The session secret of the last welcome (protocol 1.4.0): sent in every hello for the
    // session, the headset's proof that it has it. Kept here and nowhere shown.
    this.sessionSecret = saved?.sessionSecret ?? null;
    this.acked = saved?.acked ?? 0;
    this.nextSeq = saved?.nextSeq ?? this.acked + 1;
    this.events = Array.isArray(saved?.events) ? saved.events.slice() : [];
  }

  /** Give `message` (an event without seq) the next seq, keep it, return the event. */
  emit(message) {
    const event = { ...message, seq: this.nextSeq };
    this.nextSeq += 1;
    this.events.push(event);
    return event;
  }

  /** A server message's ack: drop every event it covers. Returns whether anything changed. */
  acknowledge(ack) {
    if (!Number.isInteger(ack) || ack <= this.acked) return false;
    this.acked = ack;
    this.events = this.events.filter((e) => e.seq > ack);
    if (this.nextSeq <= ack) this.nextSeq = ack + 1;
    return true;
  }

  /**
   * A welcome: returns the events to resend, in order. Resumed: those with seq > ack
   * (ack + 1, ack + 2, ...). Not resumed (a new session, or a restarted server): the old
   * events are gone and numbering restarts at ack + 1.
   */
  welcome(message) {
    const ack = message.ack;
    this.acked = ack;
    if (message.resumed && message.session_id === this.sessionId) {
      this.events = this.events.filter((e) => e.seq > ack);
      // Renumber defensively so the resent run is exactly ack + 1, ack + 2, ...
      this.events.forEach((e, i) => {
        e.seq = ack + 1 + i;
      });
    } else {
      this.events = [];
    }
    this.sessionId = message.session_id;
    this.sessionSecret = message.session_secret ?? null;
    this.nextSeq = ack + 1 + this.events.length;
    return this.events.slice();
  }

  /** Whether an unacknowledged event of `type` whose fields include `fields` waits. */
  pending(type, fields = {}) {
    return this.events.some(
      (e) => e.type === type && Object.entries(fields).every(([k, v]) => e[k] === v),
    );
  }

  /**
   * Take back an event the server could not read (its seq was not used up): later events
   * move down one seq. Returns the events to send again (those after it).
   */
  withdraw(seq) {
    const index = this.events.findIndex((e) => e.seq === seq);
    if (index < 0) return [];
    this.events.splice(index, 1);
    const later = this.events.slice(index);
    for (const e of later) e.seq -= 1;
    this.nextSeq -= 1;
    return later.slice();
  }

  /** Forget an event the server rejected (its ack covers it anyway) or the session ended. */
  reset() {
    this.sessionId = null;
    this.sessionSecret = null;
    this.acked = 0;
    this.nextSeq = 1;
    this.events = [];
  }

  toJSON() {
    return {
      sessionId: this.sessionId,
      sessionSecret: this.sessionSecret,
      acked: this.acked,
      nextSeq: this.nextSeq,
      events: this.events,
    };
  }
}

/** Order statistics of a ring of recent samples (median and p99 by nearest rank). */
export class Samples {
  constructor(capacity = 4096) {
    this.values = new Float64Array(capacity);
    this.sorted = new Float64Array(capacity);
    this.count = 0;
    this.total = 0;
  }

  add(value) {
    this.values[this.count % this.values.length] = value;
    this.count += 1;
    this.total += 1;
  }

  summary() {
    const n = Math.min(this.count, this.values.length);
    if (n === 0) return { median: null, p99: null, n: 0 };
    const view = this.sorted.subarray(0, n);
    view.set(this.values.subarray(0, n));
    view.sort();
    const rank = (q) => view[Math.min(n - 1, Math.max(0, Math.ceil(q * n) - 1))];
    return { median: rank(0.5), p99: rank(0.99), n: this.total };
  }
}
