// Reads fixtures (JSON on stdin) made by test_python_agreement.py, answers with the JS
// client's kinematics and lidar for each, so the test can compare with study.nav.
import { Lidar, unicycleStep } from '../../../study/client/static/js/sim.js';

let input = '';
process.stdin.setEncoding('utf8');
process.stdin.on('data', (chunk) => (input += chunk));
process.stdin.on('end', () => {
  const fixtures = JSON.parse(input);
  const out = fixtures.map((f) => {
    const lidar = new Lidar(f.obstacles, f.rays, f.range);
    const d = new Float64Array(f.rays);
    const h = new Int32Array(f.rays);
    const scans = f.poses.map((pose) => {
      lidar.cast(pose, d, h);
      return { distances: Array.from(d), hits: Array.from(h) };
    });
    const path = [{ ...f.start }];
    for (const [v, omega] of f.velocities) path.push(unicycleStep(path[path.length - 1], v, omega, f.dt));
    return { scans, path };
  });
  process.stdout.write(JSON.stringify(out));
});
