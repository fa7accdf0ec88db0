// The size of a freeform answer as the protocol limits it: the bytes its text takes in the
// frame, i.e. its JSON string in UTF-8 without the quotes (a line break counts 2, a CJK
// character 3). Pure module, shared by the core and the 2-D form's counter.

const encoder = new TextEncoder();

/** Bytes `text` takes inside a JSON frame (UTF-8, escapes counted, quotes not). */
export function answerBytes(text) {
  return encoder.encode(JSON.stringify(String(text))).length - 2;
}
