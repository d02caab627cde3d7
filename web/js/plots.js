// The plots under the view, on 2D canvases: per-joint angular momentum before and after the
// push (heading frame, the paper's 1/6 s samples), and the centre-of-mass path from above.
// The numbers come from the server (POST /api/v1/trace); this file only reduces and draws them.

/** Mean |L| per joint over samples `momentum[s][k] = [x, y, z]`. */
export function meanMagnitudes(momentum, joints) {
  const out = new Array(joints).fill(0);
  if (!momentum.length) return out;
  for (const sample of momentum) {
    sample.forEach(([x, y, z], k) => { out[k] += Math.hypot(x, y, z); });
  }
  return out.map((v) => v / momentum.length);
}

/** A transform fitting 2D points into a w×h box with `pad` pixels, same scale on both axes. */
export function fit(points, w, h, pad = 16) {
  let [x0, x1, y0, y1] = [Infinity, -Infinity, Infinity, -Infinity];
  for (const [x, y] of points) {
    x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y);
  }
  if (!Number.isFinite(x0)) [x0, x1, y0, y1] = [-1, 1, -1, 1];
  const span = Math.max(x1 - x0, y1 - y0, 0.5);
  const s = Math.min(w - 2 * pad, h - 2 * pad) / span;
  const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
  return ([x, y]) => [w / 2 + (x - cx) * s, h / 2 + (y - cy) * s];
}

function clear(canvas) {
  const ctx = canvas.getContext('2d');
  const w = canvas.width = canvas.clientWidth * devicePixelRatio;
  const h = canvas.height = canvas.clientHeight * devicePixelRatio;
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.fillStyle = '#fff';
  ctx.fillRect(0, 0, w, h);
  ctx.font = `${11 * devicePixelRatio}px sans-serif`;
  return { ctx, w, h, px: devicePixelRatio };
}

const BEFORE = '#7a8794', AFTER = '#e07b39', PUSH = '#d23c3c';

/**
 * Grouped bars, one pair per joint: mean |L| before (grey) and after (orange) the push, with
 * the struck joint's predicted |ΔL| marked. Returns the number of bars drawn.
 */
export function drawMomentum(canvas, { joints, before, after, struck, deltaL }) {
  const { ctx, w, h, px } = clear(canvas);
  const top = Math.max(...before, ...after, deltaL ?? 0, 1e-3);
  const base = h - 46 * px, plotH = base - 22 * px;
  const step = (w - 40 * px) / Math.max(joints.length, 1);
  let bars = 0;
  joints.forEach((name, k) => {
    const x = 36 * px + k * step;
    for (const [v, color, dx] of [[before[k], BEFORE, 0], [after[k], AFTER, step * 0.4]]) {
      if (v === undefined) continue;
      ctx.fillStyle = color;
      const bh = (v / top) * plotH;
      ctx.fillRect(x + dx, base - bh, step * 0.38, bh);
      bars++;
    }
    if (name === struck && deltaL) {
      const y = base - (deltaL / top) * plotH;
      ctx.strokeStyle = PUSH; ctx.lineWidth = 2 * px;
      ctx.beginPath(); ctx.moveTo(x - 2 * px, y); ctx.lineTo(x + step * 0.8, y); ctx.stroke();
    }
    ctx.save();
    ctx.translate(x + step * 0.4, base + 4 * px);
    ctx.rotate(Math.PI / 3);
    ctx.fillStyle = name === struck ? PUSH : '#333';
    ctx.fillText(name.slice(0, 10), 0, 0);
    ctx.restore();
  });
  ctx.fillStyle = '#333';
  ctx.fillText(`mean |L| per joint, kg·m²/s (max ${top.toFixed(2)})`, 8 * px, 14 * px);
  legend(ctx, w, px, [['before', BEFORE], ['after', AFTER], ['predicted |ΔL|', PUSH]]);
  return bars;
}

function legend(ctx, w, px, items) {
  let x = w - 250 * px;
  for (const [label, color] of items) {
    ctx.fillStyle = color; ctx.fillRect(x, 6 * px, 10 * px, 10 * px);
    ctx.fillStyle = '#333'; ctx.fillText(label, x + 14 * px, 15 * px);
    x += (label.length * 6 + 26) * px;
  }
}

/**
 * The COM path seen from above (x right, z down the page): before the push grey, after it
 * orange, the push a red dot with its force direction. Returns the number of points drawn.
 */
export function drawCom(canvas, { before, after, push, force }) {
  const { ctx, w, h, px } = clear(canvas);
  const all = [...before, ...after];
  const at = fit(all.length ? all : [[0, 0]], w, h, 24 * px);
  const path = (pts, color) => {
    if (pts.length < 2) return;
    ctx.strokeStyle = color; ctx.lineWidth = 2 * px;
    ctx.beginPath();
    pts.forEach((p, i) => { const [x, y] = at(p); if (i) ctx.lineTo(x, y); else ctx.moveTo(x, y); });
    ctx.stroke();
  };
  path(before, BEFORE);
  path(after, AFTER);
  if (push) {
    const [x, y] = at(push);
    ctx.fillStyle = PUSH;
    ctx.beginPath(); ctx.arc(x, y, 5 * px, 0, 2 * Math.PI); ctx.fill();
    if (force) {
      const n = Math.hypot(force[0], force[1]) || 1;
      ctx.strokeStyle = PUSH; ctx.lineWidth = 2 * px;
      ctx.beginPath(); ctx.moveTo(x, y); ctx.lineTo(x + (force[0] / n) * 30 * px, y + (force[1] / n) * 30 * px); ctx.stroke();
    }
  }
  ctx.fillStyle = '#333';
  ctx.fillText('centre of mass from above (x →, z ↓)', 8 * px, 14 * px);
  legend(ctx, w, px, [['before', BEFORE], ['after', AFTER], ['push', PUSH]]);
  return all.length;
}
