// Frame timing without drawing: which clip frame is due at a time, and how fast the page draws.

/** The frame of a clip with `frames` frames `frameTime` s apart shown at `t` s, looping. */
export function frameAt(t, frameTime, frames) {
  if (!(frames > 0) || !(frameTime > 0) || !Number.isFinite(t)) return 0;
  const f = Math.floor(t / frameTime);
  return ((f % frames) + frames) % frames;
}

/** The pose of a reply `poses` (`frameTime` apart, starting at `t0`) due at `t`, or null once past. */
export function replyFrame(t, t0, frameTime, poses) {
  const i = Math.floor((t - t0) / frameTime);
  if (i < 0 || !(frameTime > 0)) return poses.length ? 0 : null;
  return i < poses.length ? i : null;
}

/**
 * Draw-rate statistics over the last `window` animation frames: call `tick(now)` with each
 * requestAnimationFrame timestamp (ms); `stats()` gives frames per second (mean) and the worst
 * gap between two frames (ms).
 */
export class FrameMeter {
  constructor(window = 120) {
    this.window = window;
    this.times = [];
  }
  tick(now) {
    this.times.push(now);
    if (this.times.length > this.window + 1) this.times.shift();
  }
  stats() {
    const t = this.times;
    if (t.length < 2) return { fps: 0, worstMs: 0, frames: t.length };
    let worst = 0;
    for (let i = 1; i < t.length; i++) worst = Math.max(worst, t[i] - t[i - 1]);
    const span = t[t.length - 1] - t[0];
    return { fps: span > 0 ? (1000 * (t.length - 1)) / span : 0, worstMs: worst, frames: t.length };
  }
}
