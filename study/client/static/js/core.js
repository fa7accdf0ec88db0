// The headset's protocol logic without I/O: what the participant app does with each server
// message, press and clock tick. No DOM, no three.js, no timers: every input carries the
// time (`now`, ms on a monotonic clock) and returns the frames to send and a read-only
// view, the one thing the screens draw from. The same shape as the virtual headset's
// core (study/sim/headset.py HeadsetCore); both are driven by the scripts of
// tests/fixtures/headset_scripts.json. See docs/participant-client.md.
import { Lidar, unicycleStep } from './sim.js';
import { Outbox } from './outbox.js';
import { answerBytes } from './answers.js';

/** How long a questionnaire item stands before a press on it counts (ms, real time). */
export const LIKERT_MIN_SHOW_MS = 600;

/** Server messages that end the trial screen (a trial is only shown between them). */
const OUTSIDE_TRIALS = new Set(['demographics_form', 'instructions', 'questionnaire_form', 'freeform_form', 'done', 'aborted']);

/** Server messages that change no screen by themselves. */
const QUIET = new Set(['step', 'ack', 'heartbeat_ack']);

/** The link statuses that replace the session's screen by their own. */
const LINK_PHASES = { refused: 'refused', busy: 'refused', waiting: 'waiting', reconnecting: 'reconnecting', connecting: 'connecting', idle: 'connecting' };

function trialKey(m) {
  return `${m.trial_id}#${m.attempt}`;
}

export class HeadsetCore {
  /**
   * options: mode ('xr' | 'desktop'), saved (what `toJSON()` returned before a reload).
   */
  constructor({ mode = 'desktop', saved = null } = {}) {
    this.mode = mode;
    // (a page of an earlier version stored the outbox alone)
    this.outbox = new Outbox(saved?.outbox ?? (Array.isArray(saved?.events) ? saved : null));
    this.progress = saved?.progress ?? {}; // questionnaire answers given, by study/participant/block
    this.welcome = null;
    this.clockSpeed = 1.0;
    this.link = 'connecting';
    this.refusal = null;
    this.session = 'connecting'; // the phase the server's last command set ('trial': see trial.sub)
    this.pause = null;
    this.endReason = '';
    this.instructions = null;
    this.instructionsSent = false;
    this.trial = null;
    this.questionnaire = null;
    this.form = null; // {kind, message, sent, problem}
    this.lastError = null;
    this.version = 0; // +1 whenever the view changes
    this.cachedView = null;
  }

  get sessionId() {
    return this.outbox.sessionId;
  }

  /** What the page stores across a reload: the outbox and the questionnaire answers given. */
  toJSON() {
    return { outbox: this.outbox.toJSON(), progress: this.progress };
  }

  // -- inputs --------------------------------------------------------------------------

  /** A server message (decoded JSON). */
  receive(message, now) {
    const frames = [];
    const answersBefore = this.answersWaiting();
    if (Number.isInteger(message.ack) && message.type !== 'welcome') this.outbox.acknowledge(message.ack);
    if (OUTSIDE_TRIALS.has(message.type) && this.trial) this.trial.shown = false;
    const handler = this[`on_${message.type}`];
    if (handler) handler.call(this, message, now, frames);
    // A step moves the robot (the trial view reads it each frame), an ack or a heartbeat's
    // answer changes no screen unless it acknowledges an answer the screens wait on.
    if (!QUIET.has(message.type) || this.answersWaiting() !== answersBefore) this.changed();
    return this.result(frames, now);
  }

  /** How many events other than states wait for their ack (the screens show some of them). */
  answersWaiting() {
    let n = 0;
    for (const event of this.outbox.events) if (event.type !== 'state') n += 1;
    return n;
  }

  /** The link's status changed ('connecting', 'connected', 'reconnecting', 'waiting', 'busy', 'refused'). */
  connection(status, refusal, now) {
    this.link = status;
    if (refusal) this.refusal = refusal;
    this.changed();
    return this.result([], now);
  }

  /**
   * The participant pressed `target` (released it at `now`; it went down at `downAt`):
   * {kind: 'button', id} a panel button, {kind: 'object', id} a scene object,
   * {kind: 'key', id: 'a' | 'b' | 'confirm' | 'digit', value} a controller or keyboard key,
   * {kind: 'form', id: 'demographics' | 'freeform', answers} a 2-D form sent.
   */
  press(target, now, downAt = now) {
    const frames = [];
    const result = { restart: false };
    if (target) this.pressed(target, now, downAt, frames, result);
    this.changed();
    return { ...this.result(frames, now), restart: result.restart };
  }

  /** Time passed: sends the next state when due, ends the hold, arms a questionnaire item. */
  tick(now) {
    const frames = [];
    const before = this.version;
    const t = this.trial;
    if (t && this.phase() !== 'paused') this.advance(t, now, frames);
    const q = this.questionnaire;
    if (q && q.armedAt !== null && now >= q.armedAt) {
      q.armedAt = null;
      this.changed();
    }
    if (this.version === before && frames.length === 0) return { frames, view: this.cachedView ?? this.view(now) };
    return this.result(frames, now);
  }

  // -- server messages ------------------------------------------------------------------

  on_welcome(message, now, frames) {
    this.welcome = message;
    this.clockSpeed = Number(message.clock_speed) > 0 ? Number(message.clock_speed) : 1.0;
    if (!message.resumed) {
      // A new session (or a restarted server): the old session's progress here is void,
      // but the questionnaire answers given stay (they resume at the first unanswered item).
      if (this.trial) this.trial.sub = 'trial_ready';
      this.instructionsSent = false;
      if (this.questionnaire) this.questionnaire.sent = false;
      this.form = null;
    }
    this.session = this.session === 'done' || this.session === 'aborted' ? 'connecting' : this.session;
    frames.push(...this.outbox.welcome(message), { type: 'ready' });
  }

  on_refused(message) {
    this.refusal = message;
  }

  on_paused(message) {
    this.pause = message;
    this.session = 'paused';
  }

  on_demographics_form(message) {
    this.openForm('demographics', message);
  }

  on_freeform_form(message) {
    this.openForm('freeform', message);
  }

  openForm(kind, message) {
    this.session = kind;
    if (this.form && this.form.kind === kind) return; // the same form again: keep what is typed
    this.form = { kind, message, sent: this.outbox.pending(kind), problem: '' };
  }

  on_instructions(message) {
    this.instructions = message;
    this.session = 'instructions';
    if (!this.outbox.pending('instructions_done')) this.instructionsSent = false;
  }

  on_trial(message) {
    if (!this.trial || this.trial.key !== trialKey(message)) this.loadTrial(message);
    this.trial.shown = true;
    this.session = 'trial';
  }

  loadTrial(message) {
    const rays = this.welcome.lidar_rays;
    const range = this.welcome.lidar_range_m;
    const steps = message.drive_steps;
    const path = [];
    for (let i = 0; i <= steps; i += 1) path.push({ x: 0, y: 0, yaw: 0 });
    Object.assign(path[0], message.scenario.start);
    const dt = 1 / message.policy_hz;
    this.trial = {
      key: trialKey(message),
      message,
      ids: { trial_id: message.trial_id, attempt: message.attempt },
      objectIds: message.scenario.obstacles.map((o) => o.id),
      lidar: new Lidar(message.scenario.obstacles, rays, range),
      distances: new Float64Array(rays),
      hits: new Int32Array(rays),
      path,
      steps,
      dt,
      holdS: message.hold_s,
      sub: 'trial_ready',
      shown: true,
      starting: false, // A pressed, the drive not yet begun
      known: 0, // path[0..known] is known
      sentStep: -1, // the last state step sent: the robot moves from path[sentStep] on
      sentAt: 0, // when it was sent (ms): the motion to path[sentStep + 1] takes segMs
      segMs: (1000 * dt) / this.clockSpeed,
      aPressAt: null,
      halted: false,
      haltAt: 0,
      holdEndsAt: 0,
      importance: null,
      importanceVersion: 0,
      ranking: [],
      revisions: 0,
      rankingOpenedAt: 0,
      rankingSent: false,
      rankingEvent: null,
      resendRankingAt: null,
      notice: '',
    };
  }

  current(message) {
    const t = this.trial;
    return t && t.key === trialKey(message) ? t : null;
  }

  on_drive(message, now, frames) {
    const t = this.current(message);
    if (!t) return;
    const step = message.next_step;
    t.sub = 'driving';
    t.starting = false;
    t.notice = '';
    this.session = 'trial';
    if (t.aPressAt === null) t.aPressAt = now - (step * t.dt * 1000) / this.clockSpeed;
    if (this.outbox.pending('state', { ...t.ids, step })) return; // the link resends it
    Object.assign(t.path[step], message.pose);
    for (let i = 0; i < step; i += 1) Object.assign(t.path[i], message.pose);
    t.known = step;
    t.halted = false;
    t.segMs = (1000 * t.dt) / this.clockSpeed;
    frames.push(this.state(t, step, now));
  }

  on_step(message, now) {
    const t = this.current(message);
    if (!t) return;
    const k = message.step;
    if (k !== t.known || k >= t.steps) return; // the reply to a resent state
    if (k === t.sentStep) this.roundTripMs = now - t.sentAt; // reported once, by result()
    unicycleStep(t.path[k], message.velocity.v, message.velocity.omega, t.dt, t.path[k + 1]);
    t.known = k + 1;
    if (t.message.visualisation.xai && message.importance) {
      t.importance = message.importance;
      t.importanceVersion += 1;
    }
  }

  on_halt(message, now) {
    const t = this.current(message);
    if (!t || t.sub === 'hold' || t.sub === 'ranking') return;
    t.halted = true;
    t.holdS = message.hold_s;
    if (t.known < t.steps) {
      // e.g. a reload after the drive: stand where the server says the robot stopped
      for (let i = t.known; i <= t.steps; i += 1) Object.assign(t.path[i], message.pose);
      t.known = t.steps;
      t.sentStep = t.steps - 1;
      t.sentAt = now - t.segMs;
    }
    t.haltAt = now;
    t.sub = 'driving';
  }

  on_questionnaire_form(message, now) {
    const q = this.questionnaire;
    if (!q || q.form.block !== message.block) {
      const given = this.progress[this.progressKey(message.block)] ?? {};
      const answers = {};
      for (const item of message.items) if (Number.isInteger(given[item.id])) answers[item.id] = given[item.id];
      const first = message.items.findIndex((item) => !(item.id in answers));
      this.questionnaire = { form: message, index: first < 0 ? message.items.length : first, answers, sent: this.outbox.pending('questionnaire', { block: message.block }), shownAt: now, armedAt: now + LIKERT_MIN_SHOW_MS, problem: '' };
    }
    this.session = 'questionnaire';
  }

  on_done(message) {
    this.end(message);
  }

  on_aborted(message) {
    this.end(message);
  }

  end(message) {
    this.session = message.type;
    this.endReason = message.reason ?? '';
    this.outbox.reset(); // the next participant starts with session_id null
    this.progress = {};
  }

  on_error(message, now, frames) {
    this.lastError = message;
    const withdrawn = message.code === 'frame_too_large' ? this.withdrawUnread(frames) : null;
    const t = this.trial;
    if (t && t.rankingEvent && message.reply_to === t.rankingEvent.seq) {
      if (message.code === 'too_early') {
        // The hold is measured from the server's halt: send a new ranking once it is over.
        t.resendRankingAt = now + (1000 * t.holdS) / this.clockSpeed;
      } else if (message.code !== 'seq_conflict') {
        t.rankingSent = false;
        t.notice = `Not accepted: ${message.reason}`;
      }
    }
    // A refused answer goes back to the participant, who can change it and send it again.
    const refused = withdrawn ?? this.refusedEvent(message);
    if (!refused) return;
    if (this.form && refused.type === this.form.kind) {
      this.form.sent = false;
      this.form.problem = `Not accepted: ${message.reason}`;
    } else if (this.questionnaire && refused.type === 'questionnaire') {
      this.questionnaire.sent = false;
      this.questionnaire.problem = `Not accepted: ${message.reason}`;
    }
  }

  /** The event an error rejected for good (it used up the event's seq), or null. */
  refusedEvent(message) {
    if (!Number.isInteger(message.reply_to) || message.reply_to !== message.ack) return null;
    return this.sentEvents?.get(message.reply_to) ?? null;
  }

  /**
   * A frame the server could not read (too large) did not use up a seq: it is the first
   * unacknowledged event. Take it back; the events after it move down one seq, sent again.
   */
  withdrawUnread(frames) {
    const event = this.outbox.events[0];
    if (!event) return null;
    frames.push(...this.outbox.withdraw(event.seq));
    return event;
  }

  // -- presses --------------------------------------------------------------------------

  pressed(target, now, downAt, frames, result) {
    const phase = this.phase();
    const id = target.id;
    if (target.kind === 'form') return this.submitForm(id, target.answers, frames);
    if (target.kind === 'object') return phase === 'ranking' && this.rankObject(id);
    if (phase === 'questionnaire') return this.questionnairePress(target, now, downAt, frames);
    const key = target.kind === 'key' ? id : null;
    if (key === 'a' || id === 'start' || (id === 'next' && phase === 'instructions')) {
      if (phase === 'instructions') return this.finishInstructions(frames);
      if (phase === 'trial_ready') return this.pressA(now, frames);
      return;
    }
    if (key === 'b' || id === 'reset') return phase === 'ranking' && this.resetRanking();
    if (key === 'confirm' || id === 'confirm') {
      if (phase === 'ranking') return this.confirmRanking(now, frames);
      if (phase === 'instructions') return this.finishInstructions(frames);
      return;
    }
    if (id === 'next' && (phase === 'done' || phase === 'aborted')) {
      this.nextParticipant();
      result.restart = true;
    }
  }

  finishInstructions(frames) {
    if (this.instructionsSent || this.outbox.pending('instructions_done')) return;
    this.instructionsSent = true;
    frames.push(this.emit({ type: 'instructions_done' }));
  }

  pressA(now, frames) {
    const t = this.trial;
    if (!t || this.outbox.pending('a_press', t.ids)) return;
    t.aPressAt = now;
    t.starting = true;
    frames.push(this.emit({ type: 'a_press', ...t.ids }));
  }

  rankObject(id) {
    const t = this.trial;
    if (!t || t.rankingSent || !t.objectIds.includes(id) || t.ranking.includes(id)) return;
    t.ranking.push(id);
  }

  resetRanking() {
    const t = this.trial;
    if (!t || t.rankingSent || t.ranking.length === 0) return;
    t.ranking = [];
    t.revisions += 1;
  }

  confirmRanking(now, frames) {
    const t = this.trial;
    if (!t || t.rankingSent || t.ranking.length !== t.objectIds.length) return;
    t.rankingSent = true;
    t.notice = '';
    t.confirmedAt = now;
    frames.push(this.sendRanking(t));
  }

  sendRanking(t) {
    const responseTime = Math.max(0, (t.confirmedAt - t.rankingOpenedAt) / 1000);
    t.rankingEvent = this.emit({ type: 'ranking', ...t.ids, ranking: t.ranking.slice(), revisions: t.revisions, response_time_s: Math.round(responseTime * 1000) / 1000 });
    return t.rankingEvent;
  }

  /** Likert: a press counts only if it went down after the item had stood LIKERT_MIN_SHOW_MS. */
  questionnairePress(target, now, downAt, frames) {
    const q = this.questionnaire;
    if (!q || q.sent) return;
    if (downAt < q.shownAt + LIKERT_MIN_SHOW_MS) return; // a double press, or held through the change
    const items = q.form.items;
    const item = items[q.index];
    let value = null;
    if (target.kind === 'key' && target.id === 'digit') value = target.value;
    else if (target.kind === 'button' && target.id.startsWith('likert-')) {
      const parts = target.id.split('-');
      if (parts.slice(1, -1).join('-') !== item?.id) return;
      value = Number(parts.at(-1));
    }
    if (value !== null) {
      if (!item || !Number.isInteger(value) || value < q.form.scale.min || value > q.form.scale.max) return;
      q.answers[item.id] = value;
      this.progress[this.progressKey(q.form.block)] = { ...q.answers };
      this.showItem(q, q.index + 1, now);
    } else if ((target.id === 'back' || (target.kind === 'key' && target.id === 'b')) && q.index > 0) {
      this.showItem(q, q.index - 1, now);
    } else if ((target.id === 'confirm' || target.id === 'send') && q.index >= items.length) {
      q.sent = true;
      q.problem = '';
      const answers = {};
      for (const it of items) answers[it.id] = q.answers[it.id];
      frames.push(this.emit({ type: 'questionnaire', block: q.form.block, answers }));
    }
  }

  showItem(q, index, now) {
    q.index = index;
    q.shownAt = now;
    q.armedAt = now + LIKERT_MIN_SHOW_MS;
  }

  submitForm(kind, answers, frames) {
    const form = this.form;
    if (!form || form.kind !== kind || form.sent || this.phase() !== kind) return;
    const limit = form.message.max_answer_bytes;
    if (kind === 'freeform' && Number.isInteger(limit)) {
      const over = Object.entries(answers).filter(([, text]) => answerBytes(text) > limit);
      if (over.length) {
        form.problem = `Too long: ${over.map(([id, text]) => `${id} (${answerBytes(text)} of ${limit} bytes)`).join(', ')}. Please shorten it.`;
        return;
      }
    }
    form.sent = true;
    form.problem = '';
    frames.push(this.emit({ type: kind, answers }));
  }

  nextParticipant() {
    this.session = 'connecting';
    this.welcome = null;
    this.trial = null;
    this.questionnaire = null;
    this.form = null;
    this.instructions = null;
    this.instructionsSent = false;
    this.outbox.reset();
    this.progress = {};
  }

  // -- the clock ------------------------------------------------------------------------

  advance(t, now, frames) {
    if (t.sub === 'driving') {
      const k = t.sentStep;
      if (k >= 0 && t.known === k + 1 && k + 1 < t.steps && now >= t.sentAt + t.segMs) {
        // The next state is due once the robot has driven to the pose it is sensed at: one
        // policy step of robot time after the last state, or now if the reply came later.
        frames.push(this.state(t, k + 1, now));
      }
      if (t.halted && t.known >= t.steps && now >= t.sentAt + t.segMs) {
        t.sub = 'hold';
        t.holdEndsAt = Math.max(t.sentAt + t.segMs, t.haltAt) + (1000 * t.holdS) / this.clockSpeed;
        this.changed();
      }
    }
    if (t.sub === 'hold' && now >= t.holdEndsAt) {
      t.sub = 'ranking';
      t.rankingOpenedAt = now;
      this.changed();
    }
    if (t.resendRankingAt !== null && now >= t.resendRankingAt) {
      t.resendRankingAt = null;
      if (t.rankingSent) frames.push(this.sendRanking(t));
    }
  }

  state(t, step, now) {
    const pose = t.path[step];
    t.lidar.cast(pose, t.distances, t.hits);
    const distances = new Array(t.distances.length);
    const hitIds = new Array(t.hits.length);
    for (let i = 0; i < distances.length; i += 1) {
      distances[i] = Math.round(t.distances[i] * 1e6) / 1e6;
      hitIds[i] = t.hits[i] >= 0 ? t.lidar.ids[t.hits[i]] : null;
    }
    const goal = t.message.scenario.goal;
    t.sentStep = step;
    t.sentAt = now;
    return this.emit({
      type: 'state',
      ...t.ids,
      step,
      t: Math.round(Math.max(0, now - t.aPressAt)) / 1000,
      pose: { x: pose.x, y: pose.y, yaw: pose.yaw },
      goal: { x: goal.x, y: goal.y },
      distances,
      hit_ids: hitIds,
    });
  }

  // -- the view -------------------------------------------------------------------------

  emit(message) {
    const event = this.outbox.emit(message);
    this.sentEvents ??= new Map();
    this.sentEvents.set(event.seq, event);
    if (this.sentEvents.size > 64) this.sentEvents.delete(this.sentEvents.keys().next().value);
    return event;
  }

  progressKey(block) {
    return `${this.welcome?.study ?? ''}/${this.welcome?.participant ?? ''}/${block}`;
  }

  changed() {
    this.version += 1;
  }

  /** The one phase name: the link's when it replaces the session's screen, else the session's. */
  phase() {
    const ended = this.session === 'done' || this.session === 'aborted';
    if (ended && this.link !== 'connected') return this.session;
    const link = LINK_PHASES[this.link];
    if (link) return link;
    if (!this.welcome) return 'connecting';
    if (this.session === 'trial') return this.trial ? this.trial.sub : 'connecting';
    return this.session;
  }

  result(frames, now) {
    const roundTripMs = this.roundTripMs ?? null;
    this.roundTripMs = null;
    return { frames, view: this.view(now), roundTripMs };
  }

  /** A read-only snapshot of what the screens show (frozen at its top level). */
  view(now) {
    const phase = this.phase();
    const behind = this.session === 'trial' ? this.trial?.sub ?? 'connecting' : this.session;
    const t = this.trial;
    const q = this.questionnaire;
    const view = Object.freeze({
      version: this.version,
      phase,
      // the session's own screen, drawn behind the reconnect bar while the link is down
      behind: phase === 'reconnecting' && this.welcome ? behind : null,
      mode: this.mode,
      link: this.link,
      refusal: this.refusal,
      pause: this.pause,
      endReason: this.endReason,
      trainingTrials: this.instructions?.training_trials ?? null,
      robotRadiusM: this.welcome?.robot_radius_m ?? null, // (a 1.3 server sends none)
      instructionsSent: this.instructionsSent || this.outbox.pending('instructions_done'),
      trial: t && t.shown ? t : null,
      questionnaire: q && (phase === 'questionnaire' || behind === 'questionnaire') ? Object.freeze({ ...q, item: q.form.items[q.index] ?? null, total: q.form.items.length, armed: q.armedAt === null || now >= q.armedAt, acked: q.sent && !this.outbox.pending('questionnaire', { block: q.form.block }) }) : null,
      form: this.form ? Object.freeze({ ...this.form, acked: this.form.sent && !this.outbox.pending(this.form.kind) }) : null,
      lastError: this.lastError,
      wakeAt: this.wakeAt(),
    });
    this.cachedView = view;
    return view;
  }

  /** When `tick` next has something to do (ms), or null. */
  wakeAt() {
    const times = [];
    const t = this.trial;
    if (t) {
      if (t.sub === 'driving' && t.sentStep >= 0 && t.known === t.sentStep + 1) times.push(t.sentAt + t.segMs);
      if (t.sub === 'hold') times.push(t.holdEndsAt);
      if (t.resendRankingAt !== null) times.push(t.resendRankingAt);
    }
    if (this.questionnaire?.armedAt != null) times.push(this.questionnaire.armedAt);
    return times.length ? Math.min(...times) : null;
  }
}
