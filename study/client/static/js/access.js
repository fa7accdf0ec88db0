// Desktop mode for a keyboard and a screen reader: every pressable thing of the scene as a
// real button in a toolbar (Tab moves through them, Enter or Space presses, on an object a
// number key ranks it next), and a live region that says what the panel says. The
// toolbar shows itself when it has the focus. DOM only; what to list comes from the app.

/**
 * What the participant can press now, named for a screen reader: the shown panels'
 * buttons (their labels; a scale point with its question) and, while ranking, the unranked
 * objects (their furniture and id). specs: the panels' specs ({title, buttons: [{id,
 * label, sub}]}) or null; objects: [{id, class}]; ranking: the ids ranked so far, or null
 * outside the ranking.
 */
export function pressables(specs, objects, ranking) {
  const list = [];
  if (ranking) {
    for (const o of objects) {
      if (ranking.includes(o.id)) continue;
      list.push({ kind: 'object', id: o.id, name: `${o.class} ${o.id}: rank it ${ranking.length + 1}` });
    }
  }
  for (const spec of specs) {
    for (const b of spec?.buttons ?? []) {
      const name = b.sub ? `${b.label} (${b.sub})` : b.label;
      list.push({ kind: 'button', id: b.id, name: b.id.startsWith('likert-') ? `${name}: ${spec.title}` : name });
    }
  }
  return list;
}

/** The toolbar: `press(target)` presses; `focus(target | null)` says what has the focus. */
export class Controls {
  constructor(container, { press, focus }) {
    this.container = container;
    this.press = press;
    this.focus = focus;
    this.key = '';
    container.setAttribute('role', 'toolbar');
    container.setAttribute('aria-label', 'Study controls');
    container.addEventListener('focusout', (e) => {
      if (!container.contains(e.relatedTarget)) focus(null);
    });
  }

  /** Show `list` (pressables); rebuilt only when it changed, keeping the focus where it can. */
  update(list) {
    const key = list.map((t) => `${t.kind}:${t.id}:${t.name}`).join('|');
    if (key === this.key) return;
    this.key = key;
    const focused = document.activeElement?.dataset?.target;
    const buttons = list.map((target) => {
      const b = document.createElement('button');
      b.type = 'button';
      b.textContent = target.name;
      b.dataset.target = `${target.kind}:${target.id}`;
      b.addEventListener('click', () => this.press(target));
      b.addEventListener('focus', () => this.focus(target));
      b.addEventListener('keydown', (e) => {
        if (target.kind === 'object' && /^[1-9]$/.test(e.key)) {
          e.preventDefault();
          this.press(target);
        }
      });
      return b;
    });
    const hadFocus = this.container.contains(document.activeElement);
    this.container.replaceChildren(...buttons);
    if (hadFocus) (buttons.find((b) => b.dataset.target === focused) ?? buttons[0])?.focus();
  }
}

/** Say `text` in the live region `region` (only when it changed: a polite announcement). */
export function announce(region, text) {
  if (region.textContent !== text) region.textContent = text;
}
