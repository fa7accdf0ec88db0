// The 2-D pages (demographics, freeform): ordinary HTML forms, so the Quest Browser's
// system keyboard works. `showForm` fills `container` and calls `onSubmit(answers)` once
// every field is valid; it names what is missing otherwise.

function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') node.className = v;
    else if (k === 'text') node.textContent = v;
    else node.setAttribute(k, v);
  }
  for (const child of children) if (child) node.append(child);
  return node;
}

/** Demographics: integer fields (a 1-7 row of choices when the range is short) and choices. */
export function showDemographics(container, form, onSubmit) {
  container.replaceChildren();
  const f = el('form', { class: 'form', id: 'demographics-form', novalidate: '', 'aria-labelledby': 'demographics-title' });
  f.append(el('h1', { id: 'demographics-title', text: 'About you' }), el('p', { class: 'muted', text: 'Your answers are recorded under your participant number only.' }));
  for (const field of form.fields) {
    const row = el('div', { class: 'field' });
    const name = field.label ?? field.id;
    const grouped = field.type === 'choice' || (field.type === 'integer' && field.max - field.min <= 9);
    // A group is named by its question (aria-labelledby; a <label for> cannot name a div).
    const labelId = `demo-${field.id}-label`;
    row.append(grouped ? el('p', { class: 'label', id: labelId, text: name }) : el('label', { class: 'label', id: labelId, for: `demo-${field.id}`, text: name }));
    if (field.type === 'choice') {
      const group = el('div', { class: 'choices', id: `demo-${field.id}`, role: 'radiogroup', 'aria-labelledby': labelId, 'aria-required': 'true' });
      for (const choice of field.choices) {
        const input = el('input', { type: 'radio', name: field.id, value: choice, id: `demo-${field.id}-${slug(choice)}` });
        group.append(el('label', { class: 'choice' }, input, document.createTextNode(choice)));
      }
      row.append(group);
    } else if (field.type === 'integer' && field.max - field.min <= 9) {
      const group = el('div', { class: 'choices scale', id: `demo-${field.id}`, role: 'radiogroup', 'aria-labelledby': labelId, 'aria-required': 'true' });
      for (let v = field.min; v <= field.max; v += 1) {
        // each point says its question, so a screen reader reads more than "radio 4"
        const input = el('input', { type: 'radio', name: field.id, value: String(v), id: `demo-${field.id}-${v}`, 'aria-label': `${v} of ${field.max}, ${name}` });
        group.append(el('label', { class: 'choice' }, input, document.createTextNode(String(v))));
      }
      row.append(group);
    } else {
      row.append(el('input', { type: 'number', inputmode: 'numeric', id: `demo-${field.id}`, name: field.id, min: String(field.min ?? ''), max: String(field.max ?? ''), step: '1', 'aria-required': 'true' }));
    }
    f.append(row);
  }
  const problem = el('p', { class: 'problem', id: 'form-problem', role: 'alert' });
  f.append(problem, el('button', { type: 'submit', class: 'primary', id: 'demographics-submit', text: 'Continue' }));
  f.addEventListener('submit', (event) => {
    event.preventDefault();
    const answers = {};
    const missing = [];
    for (const field of form.fields) {
      if (field.type === 'choice' || (field.type === 'integer' && field.max - field.min <= 9)) {
        const checked = f.querySelector(`input[name="${CSS.escape(field.id)}"]:checked`);
        if (!checked) missing.push(field.label ?? field.id);
        else answers[field.id] = field.type === 'integer' ? Number(checked.value) : checked.value;
      } else {
        const value = f.querySelector(`#demo-${CSS.escape(field.id)}`).value.trim();
        const number = Number(value);
        if (value === '' || !Number.isInteger(number) || number < field.min || number > field.max) {
          missing.push(`${field.label ?? field.id} (a whole number from ${field.min} to ${field.max})`);
        } else {
          answers[field.id] = number;
        }
      }
    }
    if (missing.length) {
      problem.textContent = `Please answer: ${missing.join('; ')}.`;
      return;
    }
    problem.textContent = '';
    onSubmit(answers);
  });
  container.append(f);
}

/** Freeform: one text area per question; an empty answer is allowed (the participant may decline). */
export function showFreeform(container, form, onSubmit) {
  container.replaceChildren();
  const f = el('form', { class: 'form', id: 'freeform-form', 'aria-labelledby': 'freeform-title' });
  f.append(el('h1', { id: 'freeform-title', text: 'Last questions' }), el('p', { class: 'muted', text: 'Answer in your own words. You may leave a box empty.' }));
  for (const q of form.questions) {
    const row = el('div', { class: 'field' });
    row.append(el('label', { class: 'label', for: `ff-${q.id}`, text: q.text }));
    row.append(el('textarea', { id: `ff-${q.id}`, name: q.id, rows: '4' }));
    f.append(row);
  }
  f.append(el('button', { type: 'submit', class: 'primary', id: 'freeform-submit', text: 'Send answers' }));
  f.addEventListener('submit', (event) => {
    event.preventDefault();
    const answers = {};
    for (const q of form.questions) answers[q.id] = f.querySelector(`#ff-${CSS.escape(q.id)}`).value;
    onSubmit(answers);
  });
  container.append(f);
}

function slug(text) {
  return String(text).toLowerCase().replace(/[^a-z0-9]+/g, '-').replace(/^-|-$/g, '');
}
