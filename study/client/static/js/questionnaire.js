// The Likert questionnaire as the participant answers it, without I/O: one item at a time,
// a press that counts only once the item has stood LIKERT_MIN_SHOW_MS, Back to the item
// before, and a last screen that sends the answers or goes back. Pure (no DOM, no clock of
// its own): HeadsetCore (core.js) holds one and sends what `press` returns.

/** How long a questionnaire item stands before a press on it counts (ms, real time). */
export const LIKERT_MIN_SHOW_MS = 600;

export class Questionnaire {
  /**
   * form: the server's `questionnaire_form`; given: the answers already given to it
   * ({item id: value}, e.g. before a reload: it resumes at the first unanswered item);
   * sent: whether its answers wait for their ack.
   */
  constructor(form, given, sent, now) {
    this.form = form;
    this.answers = {};
    for (const item of form.items) if (Number.isInteger(given?.[item.id])) this.answers[item.id] = given[item.id];
    const first = form.items.findIndex((item) => !(item.id in this.answers));
    this.index = first < 0 ? form.items.length : first;
    this.sent = sent;
    this.problem = '';
    this.show(this.index, now);
  }

  get block() {
    return this.form.block;
  }

  /**
   * A press released at `now` that went down at `downAt`: a digit key or a scale button
   * answers the item shown, Back (or B) goes one item back, Send (or Confirm) on the last
   * screen sends. Returns {answered: whether an item was answered, send: the event to
   * send ({type: 'questionnaire', block, answers}) or null}.
   */
  press(target, now, downAt) {
    const none = { answered: false, send: null };
    if (this.sent) return none;
    if (downAt < this.shownAt + LIKERT_MIN_SHOW_MS) return none; // a double press, or held through the change
    const items = this.form.items;
    const item = items[this.index];
    const value = this.valueOf(target, item);
    if (value !== null) {
      const { min, max } = this.form.scale;
      if (!item || !Number.isInteger(value) || value < min || value > max) return none;
      this.answers[item.id] = value;
      this.show(this.index + 1, now);
      return { answered: true, send: null };
    } else if ((target.id === 'back' || (target.kind === 'key' && target.id === 'b')) && this.index > 0) {
      this.show(this.index - 1, now);
    } else if ((target.id === 'confirm' || target.id === 'send') && this.index >= items.length) {
      this.sent = true;
      this.problem = '';
      const answers = {};
      for (const it of items) answers[it.id] = this.answers[it.id];
      return { answered: false, send: { type: 'questionnaire', block: this.block, answers } };
    }
    return none;
  }

  /** The scale value a press gives the item shown, or null when it gives none. */
  valueOf(target, item) {
    if (target.kind === 'key' && target.id === 'digit') return target.value;
    if (target.kind !== 'button' || !target.id.startsWith('likert-')) return null;
    const parts = target.id.split('-');
    if (parts.slice(1, -1).join('-') !== item?.id) return null;
    return Number(parts.at(-1));
  }

  show(index, now) {
    this.index = index;
    this.shownAt = now;
    this.armedAt = now + LIKERT_MIN_SHOW_MS;
  }

  /** The clock: true when the item shown has just become answerable (its buttons appear). */
  tick(now) {
    if (this.armedAt === null || now < this.armedAt) return false;
    this.armedAt = null;
    return true;
  }

  /** The server refused the answers: the participant can change them and send again. */
  refused(reason) {
    this.sent = false;
    this.problem = `Not accepted: ${reason}`;
  }

  /** What the screens read (`acked`: the server has the answers). */
  view(acked, now) {
    return Object.freeze({
      form: this.form,
      index: this.index,
      answers: this.answers,
      sent: this.sent,
      shownAt: this.shownAt,
      armedAt: this.armedAt,
      problem: this.problem,
      item: this.form.items[this.index] ?? null,
      total: this.form.items.length,
      armed: this.armedAt === null || now >= this.armedAt,
      acked: this.sent && acked,
    });
  }
}
