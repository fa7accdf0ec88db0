// What each input is called in the mode a label is shown in: a headset has a trigger and
// A/B buttons, a desktop has a mouse and keys. Every label that names an input asks here.

const WORDS = {
  xr: {
    point: 'Point with the controller and pull the trigger',
    start: 'Start (A)',
    startTitle: 'Press A to start the robot',
    continue: 'Continue (A)',
    reset: 'Reset (B)',
    resetHint: 'press B or Y to start again',
    confirm: 'Confirm',
    rankAt: (n, total) => `Point at the object ranked ${n} of ${total} and pull the trigger`,
    likertHint: 'Point at your answer and pull the trigger.',
  },
  desktop: {
    point: 'Click',
    start: 'Start (Space)',
    startTitle: 'Press Space to start the robot',
    continue: 'Continue (Enter)',
    reset: 'Reset (R)',
    resetHint: 'press R to start again',
    confirm: 'Confirm (Enter)',
    rankAt: (n, total) => `Click the object ranked ${n} of ${total}`,
    likertHint: 'Click your answer or press its number key.',
  },
};

/** The words for `mode` ('xr' or 'desktop'; anything else reads as desktop). */
export function words(mode) {
  return WORDS[mode] ?? WORDS.desktop;
}
