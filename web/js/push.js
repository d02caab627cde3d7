// What a push means before it is sent: its impulse, the strength level it falls in and its force
// vector in the heading frame. Mirrors src/labels.rs (Strength::band, Strength::of_impulse,
// Direction::of_force); no drawing, so the node tests cover it.

/** Impulse bands in N·s for a 70 kg body: [lo, hi). Under A's floor still counts as A. */
export const BANDS = [
  { level: 'A', lo: 5, hi: 14 },
  { level: 'B', lo: 14, hi: 28 },
  { level: 'C', lo: 28, hi: Infinity },
];

/** The most the server accepts: |force| · duration <= 400 N·s, duration in (0, 1] s. */
export const MAX_IMPULSE = 400;

/**
 * The strength level of a push of `force` newtons for `duration` seconds on a body of `mass`
 * kg, scaled to 70 kg as the server does: `{impulse, scaled, level, below}` (`below` when
 * the scaled impulse is under band A's floor).
 */
export function strength(force, duration, mass = 70) {
  const impulse = Math.abs(force) * duration;
  const scaled = impulse * 70 / Math.max(mass, 1);
  const band = [...BANDS].reverse().find((b) => scaled >= b.lo) ?? BANDS[0];
  return { impulse, scaled, level: band.level, below: scaled < BANDS[0].lo };
}

/**
 * A force of `newtons` coming from `angleDeg` around the character, in the heading frame
 * (+Z forward, +X the body's left, Y up): 0° is a push from behind (force along +Z), 90° from
 * the body's right (force along +X), 180° from the front, 270° from its left.
 */
export function forceVector(newtons, angleDeg) {
  const a = angleDeg * Math.PI / 180;
  const round = (v) => (Math.abs(v) < 1e-9 ? 0 : v);
  return { x: round(newtons * Math.sin(a)), y: 0, z: round(newtons * Math.cos(a)) };
}

/** The direction bin of a heading-frame force, as the server labels it. */
export function direction(f) {
  if (Math.abs(f.z) >= Math.abs(f.x)) return f.z >= 0 ? 'back' : 'front';
  return f.x >= 0 ? 'right' : 'left';
}

/** Why a push would be refused, or null when the server takes it. */
export function problem(newtons, duration) {
  if (!(Number.isFinite(newtons) && newtons > 0)) return 'force must be a positive number of newtons';
  if (!(Number.isFinite(duration) && duration > 0 && duration <= 1)) return 'duration must be in (0, 1] s';
  if (newtons * duration > MAX_IMPULSE) return `impulse over ${MAX_IMPULSE} N·s`;
  return null;
}

/**
 * A push aimed by dragging on the ground: the drag (`dx`, `dz`, world metres, the way the push
 * goes) on a character heading `yaw` radians about +Y, held for `duration` s. Returns the
 * angle the force comes from (degrees, as `forceVector` takes it) and its newtons: 1,000 N per
 * metre dragged, in steps of 10 N, within 20–2,000 N and under the server's impulse limit.
 */
export function aimFromDrag(dx, dz, yaw, duration) {
  const c = Math.cos(yaw), s = Math.sin(yaw);
  // The inverse of the heading-to-world turn (scene.js headingToWorld).
  const hx = c * dx - s * dz, hz = s * dx + c * dz;
  const angle = Math.round(((Math.atan2(hx, hz) * 180 / Math.PI) + 360) % 360) % 360;
  const cap = Math.floor(MAX_IMPULSE / Math.max(duration, 1e-3) / 10) * 10;
  const newtons = Math.min(Math.max(Math.round(Math.hypot(dx, dz) * 100) * 10, 20), 2000, cap);
  return { angle, newtons };
}
