// The participant's presence (protocol 1.5.0, section 6 "Presence"): whether they are in VR
// with the page visible. The page reports it in every `ready` and as a `presence` message on
// each change; while the participant is away the drive sends no state (the server holds the
// trial and shows it again, as a new attempt when the drive or hold was cut, on their return).
// Pure: app.js says what the browser reports; core.js asks what to send.
import { speaks } from './link.js';

export class Presence {
  /** mode: 'xr' (out of VR until the page enters it) or 'desktop' (in_vr null: only `visible` counts). */
  constructor(mode) {
    this.inVR = mode === 'xr' ? false : null;
    this.visible = true;
    this.reported = false; // the server speaks 1.5.0 (its welcome says): it is told
    this.awayHold = false; // the last pause held the trial for the participant's absence
    this.welcomeBack = null; // the key of the trial shown again after that hold
  }

  get present() {
    return this.visible && this.inVR !== false;
  }

  /** Whether the drive and the hold go on: always for a server that is not told. */
  get drives() {
    return this.present || !this.reported;
  }

  fields() {
    return { in_vr: this.inVR, visible: this.visible };
  }

  /** The `ready` after `welcome`: with the presence for a 1.5 server. */
  ready(welcome) {
    this.reported = speaks(welcome.protocol_version ?? '', '1.5.0');
    return this.reported ? { type: 'ready', presence: this.fields() } : { type: 'ready' };
  }

  /** The browser's report ({in_vr, visible}); returns whether it changed and the frames to send. */
  update({ in_vr: inVR = null, visible = true }, connected) {
    if (inVR === this.inVR && Boolean(visible) === this.visible) return { changed: false, frames: [] };
    this.inVR = inVR;
    this.visible = Boolean(visible);
    return { changed: true, frames: this.reported && connected ? [{ type: 'presence', ...this.fields() }] : [] };
  }

  paused(message) {
    this.awayHold = message.reason_code === 'away';
  }

  /** A trial shown: after an away hold it is the one the participant is welcomed back to. */
  shown(key) {
    if (this.awayHold) this.welcomeBack = key;
    this.awayHold = false;
  }
}
