// A 2-D page form (demographics or freeform) as the core keeps it, without I/O: what the
// server asked, whether the answers were sent, and why they were not taken. The form
// itself is drawn by forms.js; HeadsetCore (core.js) holds one and sends what `submit`
// returns. A freeform answer over the protocol's limit (`max_answer_bytes`, counted as
// answers.js counts it) is not sent: the participant is told which and by how much.
import { answerBytes } from './answers.js';

/** Why `answers` cannot be sent under `limit` bytes per answer ('' when they can). */
export function tooLong(answers, limit) {
  if (!Number.isInteger(limit)) return '';
  const over = Object.entries(answers).filter(([, text]) => answerBytes(text) > limit);
  if (!over.length) return '';
  return `Too long: ${over.map(([id, text]) => `${id} (${answerBytes(text)} of ${limit} bytes)`).join(', ')}. Please shorten it.`;
}

export class PageForm {
  /** kind: 'demographics' | 'freeform'; message: the server's form; sent: whether its answers wait for their ack. */
  constructor(kind, message, sent) {
    this.kind = kind;
    this.message = message;
    this.sent = sent;
    this.problem = '';
  }

  /** The participant sent the form: the event to send, or null (already sent, or too long). */
  submit(answers) {
    if (this.sent) return null;
    this.problem = this.kind === 'freeform' ? tooLong(answers, this.message.max_answer_bytes) : '';
    if (this.problem) return null;
    this.sent = true;
    return { type: this.kind, answers };
  }

  /** The server refused the answers: the participant can change them and send again. */
  refused(reason) {
    this.sent = false;
    this.problem = `Not accepted: ${reason}`;
  }

  /** What the screens read (`acked`: the server has the answers). */
  view(acked) {
    return Object.freeze({ kind: this.kind, message: this.message, sent: this.sent, problem: this.problem, acked: this.sent && acked });
  }
}
