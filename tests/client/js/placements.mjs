// Reads [{scenario, eye}] (JSON on stdin) from test_layout_check.py and answers with the
// trial bar's placement for each (study/client/static/js/layout.js).
import { TRIAL_BAR, placeTrialBar } from '../../../study/client/static/js/layout.js';

let input = '';
process.stdin.setEncoding('utf8');
process.stdin.on('data', (chunk) => (input += chunk));
process.stdin.on('end', () => {
  const out = JSON.parse(input).map(({ scenario, eye }) => {
    const { position, forward, right, up, width, height, clear } = placeTrialBar(scenario, eye);
    return { position, forward, right, up, width, height, clear };
  });
  process.stdout.write(JSON.stringify({ bar: TRIAL_BAR, placements: out }));
});
