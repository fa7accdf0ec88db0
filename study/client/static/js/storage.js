// What the page keeps in localStorage: the core's outbox and questionnaire answers under the
// pairing token (so a reload resumes the session) and the device's id. A private window or
// a full store loses nothing of the running session: only a reload then starts afresh.

export class PageStore {
  constructor(token, storage = globalThis.localStorage) {
    this.key = `xvr.client.outbox.${token}`;
    this.storage = storage;
  }

  /** What `save` stored for this token, or null. */
  load() {
    try {
      return JSON.parse(this.storage.getItem(this.key) ?? 'null');
    } catch {
      return null;
    }
  }

  /** Keep `core` (its toJSON()). */
  save(core) {
    try {
      this.storage.setItem(this.key, JSON.stringify(core));
    } catch {
      /* private mode or full: the session still runs, a reload starts a new connection */
    }
  }

  /** This browser's device id (made once, then kept). */
  deviceId() {
    const key = 'xvr.client.device_id';
    let id = this.storage.getItem(key);
    if (!id) {
      id = `web-${Math.random().toString(36).slice(2, 10)}`;
      this.storage.setItem(key, id);
    }
    return id;
  }
}
