// One trial's protocol state, without I/O: the robot's path as far as the server's steps
// made it known, the state due next, the hold after the halt, and the participant's ranking.
// Pure (no DOM, no three.js, no timers): HeadsetCore (core.js) feeds it the trial's server
// messages and the clock; the events it sends go through the core's `emit` (the outbox),
// into the `frames` each call is given. The screens and the scene read its fields.
import { Lidar, unicycleStep } from './sim.js';

/** A trial attempt's key: a new attempt of the same trial is a new trial here. */
export function trialKey(message) {
  return `${message.trial_id}#${message.attempt}`;
}

export class Trial {
  /**
   * message: the server's `trial`; welcome: the session's `welcome` (lidar rays and range);
   * clockSpeed: robot seconds per real second; emit(event): the event with its seq, queued.
   */
  constructor(message, welcome, clockSpeed, emit) {
    const rays = welcome.lidar_rays;
    const steps = message.drive_steps;
    const path = [];
    for (let i = 0; i <= steps; i += 1) path.push({ x: 0, y: 0, yaw: 0 });
    Object.assign(path[0], message.scenario.start);
    this.emit = emit;
    this.clockSpeed = clockSpeed;
    this.key = trialKey(message);
    this.message = message;
    this.ids = { trial_id: message.trial_id, attempt: message.attempt };
    this.objectIds = message.scenario.obstacles.map((o) => o.id);
    this.lidar = new Lidar(message.scenario.obstacles, rays, welcome.lidar_range_m);
    this.distances = new Float64Array(rays);
    this.hits = new Int32Array(rays);
    this.path = path;
    this.steps = steps;
    this.dt = 1 / message.policy_hz;
    this.holdS = message.hold_s;
    this.sub = 'trial_ready'; // 'trial_ready' | 'driving' | 'hold' | 'ranking'
    this.shown = true;
    this.starting = false; // A pressed, the drive not yet begun
    this.known = 0; // path[0..known] is known
    this.sentStep = -1; // the last state step sent: the robot moves from path[sentStep] on
    this.sentAt = 0; // when it was sent (ms): the motion to path[sentStep + 1] takes segMs
    this.segMs = this.stepMs();
    this.aPressAt = null;
    this.halted = false;
    this.haltAt = 0;
    this.holdEndsAt = 0;
    this.importance = null;
    this.importanceVersion = 0;
    this.ranking = [];
    this.revisions = 0;
    this.rankingOpenedAt = 0;
    this.rankingSent = false;
    this.rankingEvent = null;
    this.resendRankingAt = null;
    this.notice = '';
  }

  /** One policy step in real milliseconds. */
  stepMs() {
    return (1000 * this.dt) / this.clockSpeed;
  }

  // -- the server's messages --------------------------------------------------------------

  /** `drive`: the drive (re)starts at `next_step`; `statePending`: that state is queued already. */
  drive(message, now, statePending, frames) {
    const step = message.next_step;
    this.sub = 'driving';
    this.starting = false;
    this.notice = '';
    if (this.aPressAt === null) this.aPressAt = now - (step * this.dt * 1000) / this.clockSpeed;
    if (statePending) return; // the link resends it
    Object.assign(this.path[step], message.pose);
    for (let i = 0; i < step; i += 1) Object.assign(this.path[i], message.pose);
    this.known = step;
    this.halted = false;
    this.segMs = this.stepMs();
    frames.push(this.state(step, now));
  }

  /** `step`: the robot's next velocity; returns the state's round trip (ms) when it answers the last state sent. */
  step(message, now) {
    const k = message.step;
    if (k !== this.known || k >= this.steps) return null; // the reply to a resent state
    const roundTripMs = k === this.sentStep ? now - this.sentAt : null;
    unicycleStep(this.path[k], message.velocity.v, message.velocity.omega, this.dt, this.path[k + 1]);
    this.known = k + 1;
    if (this.message.visualisation.xai && message.importance) {
      this.importance = message.importance;
      this.importanceVersion += 1;
    }
    return roundTripMs;
  }

  /** `halt`: the drive is over; the hold begins once the robot is drawn at its last pose. */
  halt(message, now) {
    if (this.sub === 'hold' || this.sub === 'ranking') return;
    this.halted = true;
    this.holdS = message.hold_s;
    if (this.known < this.steps) {
      // e.g. a reload after the drive: stand where the server says the robot stopped
      for (let i = this.known; i <= this.steps; i += 1) Object.assign(this.path[i], message.pose);
      this.known = this.steps;
      this.sentStep = this.steps - 1;
      this.sentAt = now - this.segMs;
    }
    this.haltAt = now;
    this.sub = 'driving';
  }

  /** An `error` that replies to the ranking sent: wait out the hold and send again, or let the participant rank again. */
  rankingRefused(message, now) {
    if (!this.rankingEvent || message.reply_to !== this.rankingEvent.seq) return;
    if (message.code === 'too_early') {
      // The hold is measured from the server's halt: send a new ranking once it is over.
      this.resendRankingAt = now + (1000 * this.holdS) / this.clockSpeed;
    } else if (message.code !== 'seq_conflict') {
      this.rankingSent = false;
      this.notice = `Not accepted: ${message.reason}`;
    }
  }

  // -- the participant's presses ----------------------------------------------------------

  /** A pressed: the drive is asked for (once). `aPressPending`: an `a_press` is queued already. */
  pressA(now, aPressPending, frames) {
    if (aPressPending) return;
    this.aPressAt = now;
    this.starting = true;
    frames.push(this.emit({ type: 'a_press', ...this.ids }));
  }

  rankObject(id) {
    if (this.rankingSent || !this.objectIds.includes(id) || this.ranking.includes(id)) return;
    this.ranking.push(id);
  }

  resetRanking() {
    if (this.rankingSent || this.ranking.length === 0) return;
    this.ranking = [];
    this.revisions += 1;
  }

  confirmRanking(now, frames) {
    if (this.rankingSent || this.ranking.length !== this.objectIds.length) return;
    this.rankingSent = true;
    this.notice = '';
    this.confirmedAt = now;
    frames.push(this.sendRanking());
  }

  sendRanking() {
    const responseTime = Math.max(0, (this.confirmedAt - this.rankingOpenedAt) / 1000);
    this.rankingEvent = this.emit({ type: 'ranking', ...this.ids, ranking: this.ranking.slice(), revisions: this.revisions, response_time_s: Math.round(responseTime * 1000) / 1000 });
    return this.rankingEvent;
  }

  // -- the clock --------------------------------------------------------------------------

  /** Time passed: the next state when due, the hold, the ranking; true when the screen changed. */
  advance(now, frames) {
    let changed = false;
    if (this.sub === 'driving') {
      const k = this.sentStep;
      if (k >= 0 && this.known === k + 1 && k + 1 < this.steps && now >= this.sentAt + this.segMs) {
        // The next state is due once the robot has driven to the pose it is sensed at: one
        // policy step of robot time after the last state, or now if the reply came later.
        frames.push(this.state(k + 1, now));
      }
      if (this.halted && this.known >= this.steps && now >= this.sentAt + this.segMs) {
        this.sub = 'hold';
        this.holdEndsAt = Math.max(this.sentAt + this.segMs, this.haltAt) + (1000 * this.holdS) / this.clockSpeed;
        changed = true;
      }
    }
    if (this.sub === 'hold' && now >= this.holdEndsAt) {
      this.sub = 'ranking';
      this.rankingOpenedAt = now;
      changed = true;
    }
    if (this.resendRankingAt !== null && now >= this.resendRankingAt) {
      this.resendRankingAt = null;
      if (this.rankingSent) frames.push(this.sendRanking());
    }
    return changed;
  }

  /** The `state` event of `step`: the robot's pose there and what the lidar senses. */
  state(step, now) {
    const pose = this.path[step];
    this.lidar.cast(pose, this.distances, this.hits);
    const distances = new Array(this.distances.length);
    const hitIds = new Array(this.hits.length);
    for (let i = 0; i < distances.length; i += 1) {
      distances[i] = Math.round(this.distances[i] * 1e6) / 1e6;
      hitIds[i] = this.hits[i] >= 0 ? this.lidar.ids[this.hits[i]] : null;
    }
    const goal = this.message.scenario.goal;
    this.sentStep = step;
    this.sentAt = now;
    return this.emit({
      type: 'state',
      ...this.ids,
      step,
      t: Math.round(Math.max(0, now - this.aPressAt)) / 1000,
      pose: { x: pose.x, y: pose.y, yaw: pose.yaw },
      goal: { x: goal.x, y: goal.y },
      distances,
      hit_ids: hitIds,
    });
  }

  /** When `advance` next has something to do (ms), or null. */
  wakeAt() {
    const times = [];
    if (this.sub === 'driving' && this.sentStep >= 0 && this.known === this.sentStep + 1) times.push(this.sentAt + this.segMs);
    if (this.sub === 'hold') times.push(this.holdEndsAt);
    if (this.resendRankingAt !== null) times.push(this.resendRankingAt);
    return times.length ? Math.min(...times) : null;
  }
}
