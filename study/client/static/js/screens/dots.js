// Three dots that move while the page waits on something, so a waiting screen never looks frozen.

const FRAMES = ['\u25cf \u25cb \u25cb', '\u25cb \u25cf \u25cb', '\u25cb \u25cb \u25cf'];

export function dotsFrame(n) {
  return FRAMES[n % FRAMES.length];
}
