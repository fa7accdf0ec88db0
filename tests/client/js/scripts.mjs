// The shared headset scripts (tests/fixtures/headset_scripts.json), resolved: each `$like`
// replaced by the named message with the step's fields over it.
import { readFileSync } from 'node:fs';

const FIXTURE = new URL('../../fixtures/headset_scripts.json', import.meta.url);

export function loadScripts() {
  const doc = JSON.parse(readFileSync(FIXTURE, 'utf8'));
  const resolve = (message) => {
    if (!message || !('$like' in message)) return message;
    const { $like: name, ...changes } = message;
    return { ...structuredClone(doc.messages[name]), ...changes };
  };
  return doc.scripts.map((script) => ({ ...script, steps: script.steps.map((step) => ({ ...step, server: resolve(step.server) })) }));
}

/** Whether `frame` has every field `expected` lists, with equal values (null: also left out). */
export function matches(frame, expected) {
  return Object.entries(expected).every(([k, v]) => JSON.stringify(frame?.[k] ?? null) === JSON.stringify(v));
}
