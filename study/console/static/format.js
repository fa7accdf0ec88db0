// Number, time and duration formatting for the console. Pure.

/** A number with `digits` decimals, or "–". */
export const fmt = (value, digits = 2) => (value == null || !Number.isFinite(Number(value)) ? "–" : Number(value).toFixed(digits));

/** Unix seconds as a time of day ("14:05:12"), or "–". */
export const clock = (t) => (t == null ? "–" : new Date(t * 1000).toLocaleTimeString([], { hour12: false }));

/** Seconds as "2 min 5 s" or "4.2 s". */
export function duration(s) {
  if (s == null || !Number.isFinite(s)) return "–";
  const m = Math.floor(s / 60);
  return m > 0 ? `${m} min ${Math.round(s - 60 * m)} s` : `${s.toFixed(1)} s`;
}

/** Seconds as a stopwatch ("23:10", "1:02:03"). */
export function stopwatch(s) {
  if (s == null || !Number.isFinite(s)) return "–";
  const total = Math.floor(s);
  const h = Math.floor(total / 3600);
  const mm = String(Math.floor((total % 3600) / 60)).padStart(h ? 2 : 1, "0");
  const ss = String(total % 60).padStart(2, "0");
  return h ? `${h}:${mm}:${ss}` : `${mm}:${ss}`;
}
