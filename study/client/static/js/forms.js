// The 2-D pages (demographics, freeform): ordinary HTML forms, so the Quest Browser's
// system keyboard works. `showDemographics` and `showFreeform` fill `container` and call
// `onSubmit(answers)` once every field is valid; they name what is missing otherwise.
import { answerBytes } from './answers.js';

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

/**
 * Freeform: one text area per question; an empty answer is allowed (the participant may
 * decline). Each box counts its answer against the protocol's limit (`max_answer_bytes`
 * of the form: bytes, so a CJK character counts 3) and the form is not sent while one is over.
 */
export function showFreeform(container, form, onSubmit) {
  container.replaceChildren();
  const limit = Number.isInteger(form.max_answer_bytes) ? form.max_answer_bytes : null;
  const f = el('form', { class: 'form', id: 'freeform-form', novalidate: '', 'aria-labelledby': 'freeform-title' });
  f.append(el('h1', { id: 'freeform-title', text: 'Last questions' }), el('p', { class: 'muted', text: 'Answer in your own words. You may leave a box empty.' }));
  const counters = [];
  for (const q of form.questions) {
    const row = el('div', { class: 'field' });
    row.append(el('label', { class: 'label', for: `ff-${q.id}`, text: q.text }));
    const box = el('textarea', { id: `ff-${q.id}`, name: q.id, rows: '4', 'aria-describedby': `ff-${q.id}-count` });
    row.append(box);
    if (limit !== null) {
      const counter = el('p', { class: 'counter muted', id: `ff-${q.id}-count`, 'aria-live': 'polite' });
      const count = () => {
        const used = answerBytes(box.value);
        counter.textContent = used > limit ? `${used} of ${limit} bytes: too long by ${used - limit}` : `${used} of ${limit} bytes`;
        counter.classList.toggle('over', used > limit);
        return used <= limit;
      };
      box.addEventListener('input', count);
      count();
      counters.push(count);
      row.append(counter);
    }
    f.append(row);
  }
  const problem = el('p', { class: 'problem', id: 'form-problem', role: 'alert' });
  f.append(problem, el('button', { type: 'submit', class: 'primary', id: 'freeform-submit', text: 'Send answers' }));
  f.addEventListener('submit', (event) => {
    event.preventDefault();
    if (!counters.map((count) => count()).every(Boolean)) {
      problem.textContent = 'An answer is too long: please shorten it (the counter under each box says by how much).';
      return;
    }
    problem.textContent = '';
    const answers = {};
    for (const q of form.questions) answers[q.id] = f.querySelector(`#ff-${CSS.escape(q.id)}`).value;
    onSubmit(answers);
  });
  container.append(f);
}

/** Show why the server did not take the form's answers (empty: nothing to show). */
export function showFormProblem(container, text) {
  const problem = container.querySelector('#form-problem');
  if (problem && text) problem.textContent = text;
}

function slug(text) {
  return String(text).toLowerCase().replace(/[^a-z0-9]+/g, '-').replace(/^-|-$/g, '');
}
