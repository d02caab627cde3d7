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

/**
 * Dynamic resolution: the share of the device's pixel ratio the 3D view draws at, so that it
 * keeps up with the display. Call `tick(now)` with each requestAnimationFrame timestamp (ms);
 * it returns a new scale when one is due, else null. Every `window` frames it looks at the
 * mean frame interval: slower than `target` frames per second by more than `slack` twice in a
 * row, the scale drops at once to what should fit (a frame's cost goes with its pixels, the
 * scale squared);
 * at the target for `patience` windows, it rises a step. A rise that turns out too slow doubles
 * the patience before the next one (up to `maxPatience`), so the scale settles instead of
 * see-sawing. Gaps over 250 ms (a hidden tab, a debugger) are not counted.
 */
export class ResolutionScaler {
  constructor({ target = 60, min = 0.4, window = 20, slack = 0.08, step = 1.1, patience = 6, maxPatience = 96 } = {}) {
    Object.assign(this, { target, min, window, slack, step, patience, maxPatience });
    this.scale = 1;
    this.last = null;
    this.sum = 0;
    this.count = 0;
    this.calm = 0;
    this.raised = false;
    this.slowBefore = false;
  }
  tick(now) {
    const dt = this.last === null ? null : now - this.last;
    this.last = now;
    if (dt === null || dt <= 0 || dt > 250) return null;
    this.sum += dt;
    if (++this.count < this.window) return null;
    const fps = (1000 * this.count) / this.sum;
    this.sum = 0;
    this.count = 0;
    const old = this.scale;
    const slow = fps < this.target * (1 - this.slack);
    // One slow window after a rise is the rise failing; otherwise it takes two in a row, so
    // a one-off stall (a reply being decoded, a plot drawn) does not cost resolution.
    if (slow && (this.raised || this.slowBefore)) {
      if (this.raised) this.patience = Math.min(this.patience * 2, this.maxPatience);
      this.raised = false;
      this.slowBefore = false;
      this.calm = 0;
      // Pixels go with the scale squared; aim a little under what would just fit.
      this.scale = Math.max(this.min, Math.min(old * 0.95, old * Math.sqrt(fps / this.target) * 0.95));
    } else if (slow) {
      this.slowBefore = true;
    } else {
      this.slowBefore = false;
      this.raised = false; // the last rise, if any, held
      if (++this.calm >= this.patience && old < 1) {
        this.calm = 0;
        this.raised = true;
        this.scale = Math.min(1, old * this.step);
      }
    }
    return this.scale !== old ? this.scale : null;
  }
}

/** A pose to write into: no rotations, the root at the origin. */
export function emptyPose() {
  return { time: 0, root: { x: 0, y: 0, z: 0 }, rotations: [] };
}

/**
 * The pose a share `t` (0..1) of the way from pose `a` to pose `b` (`{time, root, rotations}`):
 * the root moves on a straight line, each rotation takes the shorter way (normalized lerp,
 * close to slerp over one reply frame). Replies arrive at fewer frames per second than the
 * page draws; drawing between them keeps the motion smooth. Writes into `out` when given.
 */
export function blendPoses(a, b, t, out = emptyPose()) {
  const s = 1 - t;
  out.time = s * a.time + t * b.time;
  out.root.x = s * a.root.x + t * b.root.x;
  out.root.y = s * a.root.y + t * b.root.y;
  out.root.z = s * a.root.z + t * b.root.z;
  const n = Math.min(a.rotations.length, b.rotations.length);
  out.rotations.length = n;
  for (let j = 0; j < n; j++) {
    const p = a.rotations[j], q = b.rotations[j];
    const k = p.x * q.x + p.y * q.y + p.z * q.z + p.w * q.w < 0 ? -t : t;
    const x = s * p.x + k * q.x, y = s * p.y + k * q.y, z = s * p.z + k * q.z, w = s * p.w + k * q.w;
    const len = Math.hypot(x, y, z, w) || 1;
    const r = out.rotations[j] ?? (out.rotations[j] = { x: 0, y: 0, z: 0, w: 1 });
    r.x = x / len; r.y = y / len; r.z = z / len; r.w = w / len;
  }
  return out;
}

/** The pose of `poses` (`frameTime` apart from `t0`) at time `t`, drawn between frames. */
export function poseAt(t, t0, frameTime, poses, out) {
  if (!poses.length) return null;
  const f = frameTime > 0 ? Math.max(0, (t - t0) / frameTime) : 0;
  const i = Math.min(Math.floor(f), poses.length - 1);
  if (i === poses.length - 1) return poses[i];
  return blendPoses(poses[i], poses[i + 1], f - i, out);
}
