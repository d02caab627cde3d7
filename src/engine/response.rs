//! The physically implied part of a reaction: where the push sends the centre of mass.
//!
//! A push of horizontal impulse J (N·s) on a body of mass m changes the velocity of its centre
//! of mass (COM) by Δv = J/m along the push, whatever joint it lands on (Newton's second law;
//! the vertical part is taken by the legs and ignored). The body does not keep that velocity:
//! once its balance response starts (ankle and hip torques, a recovery step) the velocity
//! relative to the nominal motion decays. Relative to the nominal motion, along the push:
//! - while the force acts (0 ≤ t < Δt): v = Δv·t/Δt (a constant force),
//! - until the balance response starts (t < t_r = max([`ResponseConfig::latency`], Δt)): v = Δv,
//! - then v = Δv·exp(−(t − t_r)/τ), τ = [`ResponseConfig::recovery`],
//!
//! so the COM ends Δv·(t_r − Δt/2 + τ) further along the push than it would have been
//! (≈ 0.63 m for a 40 N·s shove on 70 kg with the defaults), and 0.2 s after the push its
//! relative velocity is still ≈ Δv.
//!
//! τ = 1 s: recovery steps arrest a pushed body over about a second, not at once. It was chosen
//! on the second sample database (`recoil db build-sample --seed 2`) by the root error of the
//! rows whose nominal future is known (layered on the base capture; streamed with the intended
//! path): τ = 0.35, 0.6, 1.0, 1.5 and 2.5 s gave 15.11, 13.30, **12.58**, 12.64 and 13.06 cm
//! layered. On the first (seed 1, held out) 0.35 → 1.0 s took that row from 14.24 to 11.58 cm
//! and "with force" streamed from 87 to 89 % (docs/evaluation.md).
//!
//! The continuation's COM follows the nominal future plus that displacement, plus the retrieved
//! reaction's own sideways deviation from its unperturbed twin when the twin is known and
//! [`ResponseConfig::twin_deviation`] is set ([`across_deviation`]): the retrieved clip shapes
//! the pose, the force decides where the body goes ([`steer`]).

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::mocap::kinematics;
use crate::mocap::{Clip, Skeleton};
use crate::physics::body::BodyModel;

/// Parameters of the push response.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ResponseConfig {
    /// Steer the continuation's COM by the push; false keeps the retrieved clip's own path
    /// (the paper's blending).
    pub enabled: bool,
    /// Seconds from the start of the push until the balance response slows the body (human
    /// postural responses start 0.1–0.15 s after a perturbation).
    pub latency: f32,
    /// Time constant (s) of the decay of the push's extra COM velocity once balance responds.
    pub recovery: f32,
    /// Add the retrieved reaction's deviation from its unperturbed twin across its push (the
    /// part along its push is replaced by this push's physics). Off by default: another take's
    /// sideways drift is not this push's, and the root error said so on every database
    /// evaluated (docs/evaluation.md, "The push's velocity decays over a second").
    pub twin_deviation: bool,
}

impl Default for ResponseConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            latency: 0.15,
            recovery: 1.0,
            twin_deviation: false,
        }
    }
}

impl ResponseConfig {
    /// Relative COM displacement (m) along the push at `t` seconds after it starts, for a
    /// velocity change `dv` (m/s) delivered over `duration` seconds.
    pub fn displacement(&self, t: f32, dv: f32, duration: f32) -> f32 {
        let d = duration.max(1e-4);
        let tr = self.latency.max(d);
        let tau = self.recovery.max(1e-3);
        if t <= 0.0 {
            0.0
        } else if t < d {
            dv * t * t / (2.0 * d)
        } else if t < tr {
            dv * (d / 2.0 + (t - d))
        } else {
            dv * (tr - d / 2.0 + tau * (1.0 - (-(t - tr) / tau).exp()))
        }
    }

    /// The horizontal COM offsets (m, world) of a push of `impulse` (N·s, world) lasting
    /// `duration` s on a body of `mass` kg, at `n` frames `dt` apart from the push.
    pub fn offsets(&self, impulse: Vec3, mass: f32, duration: f32, dt: f32, n: usize) -> Vec<Vec3> {
        let j = impulse.with_y(0.0);
        let dv = j.length() / mass.max(1.0);
        let dir = j.normalize_or_zero();
        (0..n)
            .map(|f| dir * self.displacement(f as f32 * dt, dv, duration))
            .collect()
    }
}

/// Whole-body COM (m, world) of every frame of `clip`.
pub fn com_path(body: &BodyModel, clip: &Clip) -> Vec<Vec3> {
    com_path_sampled(body, clip, 1)
}

/// Frames per second the engine computes the COM at ([`com_path_sampled`]): between samples
/// the COM's offset from the root changes smoothly.
pub const COM_RATE: f32 = 15.0;

/// [`com_path`] with the pose's COM computed every `step` frames (and at the last); between
/// them the COM's offset from the root is interpolated linearly and added to the frame's own
/// root. Exact at the sampled frames.
pub fn com_path_sampled(body: &BodyModel, clip: &Clip, step: usize) -> Vec<Vec3> {
    com_path_window(body, &clip.skeleton, clip, 0, clip.frames(), step)
}

/// [`com_path_sampled`] of frames `first .. first + frames` of `clip` (clamped to its end) posed
/// on the skeleton `skel` (of the same kind), without copying them out.
pub fn com_path_window(
    body: &BodyModel,
    skel: &Skeleton,
    clip: &Clip,
    first: usize,
    frames: usize,
    step: usize,
) -> Vec<Vec3> {
    let n = frames.min(clip.frames().saturating_sub(first));
    if n == 0 {
        return Vec::new();
    }
    let step = step.max(1);
    let root_at = |f: usize| clip.root_translation[first + f];
    // The sampled frames: every `step`-th, and the last.
    let mut sampled: Vec<usize> = (0..n).step_by(step).collect();
    if sampled.last() != Some(&(n - 1)) {
        sampled.push(n - 1);
    }
    // Their poses, in one batched pass, and COM offsets from the root.
    let refs: Vec<kinematics::FrameRef> = sampled
        .iter()
        .map(|&f| kinematics::FrameRef {
            root: root_at(f),
            rotations: clip.frame_rotations(first + f),
            translations: None,
        })
        .collect();
    // Only the joints the COM reads are posed, and summed where they are posed.
    let posed = body.kinematic_joints(skel, &[]);
    let offsets: Vec<Vec3> = body
        .coms(skel, &refs, &posed)
        .into_iter()
        .zip(&refs)
        .map(|(c, r)| c - r.root)
        .collect();
    let mut out = Vec::with_capacity(n);
    for (w, pair) in sampled.windows(2).enumerate() {
        let (f0, f1) = (pair[0], pair[1]);
        let (o0, o1) = (offsets[w], offsets[w + 1]);
        for f in f0..f1 {
            let w = (f - f0) as f32 / (f1 - f0) as f32;
            out.push(root_at(f) + o0.lerp(o1, w));
        }
    }
    out.push(root_at(n - 1) + offsets[offsets.len() - 1]);
    out
}

/// Frames between COM samples at [`COM_RATE`] for a frame time (s).
pub fn sample_step(frame_time: f32) -> usize {
    ((1.0 / (COM_RATE * frame_time.max(1e-4))).round() as usize).max(1)
}

/// Moves the root of every frame of `out` horizontally so that its COM lands on
/// `target[f]` horizontally (the root's height, and so the feet, stay as they are). Frames past
/// the end of `target` keep its last shift.
pub fn steer(out: &mut Clip, body: &BodyModel, target: &[Vec3]) {
    if target.is_empty() {
        return;
    }
    let com = com_path_sampled(body, out, sample_step(out.frame_time));
    let mut shift = Vec3::ZERO;
    for (f, c) in com.iter().enumerate() {
        if let Some(t) = target.get(f) {
            shift = (*t - *c).with_y(0.0);
        }
        out.root_translation[f] += shift;
    }
}

/// The root position of `clip` at `n` times `t0 + k·dt` (s), linearly interpolated; past the
/// end the last frame is held.
pub fn resample_root(clip: &Clip, t0: f32, dt: f32, n: usize) -> Vec<Vec3> {
    let last = clip.frames().saturating_sub(1);
    (0..n)
        .map(|k| {
            let x = ((t0 + k as f32 * dt) / clip.frame_time).clamp(0.0, last as f32);
            let (f0, w) = (x.floor() as usize, x.fract());
            let f1 = (f0 + 1).min(last);
            clip.root_translation[f0].lerp(clip.root_translation[f1], w)
        })
        .collect()
}

/// A retrieved reaction's own deviation from its unperturbed twin, across its push, carried over
/// to this push. `pushed` and `twin` are root paths from the push on (the event's world frame),
/// `event_dir` the event's push direction in that frame, `push_dir` this push's direction in the
/// character's world, `scale` the ratio of body sizes; the result is in the character's world. The part along the event's push is left
/// out (this push's physics replaces it); the sideways part keeps its side relative to the push
/// (to the push's left stays to its left). Horizontal, zero at the push.
pub fn across_deviation(
    pushed: &[Vec3],
    twin: &[Vec3],
    event_dir: Vec3,
    push_dir: Vec3,
    scale: f32,
) -> Vec<Vec3> {
    let e = event_dir.with_y(0.0).normalize_or_zero();
    let q = push_dir.with_y(0.0).normalize_or_zero();
    let (e_left, q_left) = (Vec3::Y.cross(e), Vec3::Y.cross(q));
    let start = match (pushed.first(), twin.first()) {
        (Some(a), Some(b)) => *a - *b,
        _ => return Vec::new(),
    };
    pushed
        .iter()
        .zip(twin)
        .map(|(a, b)| q_left * ((*a - *b - start).dot(e_left) * scale))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_velocity_change_is_the_impulse_over_the_mass_then_it_decays() {
        let cfg = ResponseConfig::default();
        let (dv, d) = (0.5, 0.1);
        let v = |t: f32| {
            let h = 1e-3;
            (cfg.displacement(t + h, dv, d) - cfg.displacement(t - h, dv, d)) / (2.0 * h)
        };
        assert!((v(0.05) - dv / 2.0).abs() < 1e-2, "{}", v(0.05));
        assert!((v(0.12) - dv).abs() < 1e-2, "{}", v(0.12));
        assert!(v(0.2) > 0.8 * dv && v(0.2) < dv, "{}", v(0.2));
        // Five time constants after the response starts, the extra velocity is all but gone.
        let settled = cfg.latency + 5.0 * cfg.recovery;
        assert!(v(settled) < 0.01 * dv, "{}", v(settled));
        // Continuous, monotone, settling at Δv·(t_r − Δt/2 + τ).
        let end = dv * (cfg.latency - d / 2.0 + cfg.recovery);
        assert!((cfg.displacement(30.0, dv, d) - end).abs() < 1e-4);
        let mut prev = 0.0;
        for k in 0..300 {
            let x = cfg.displacement(k as f32 * 0.01, dv, d);
            assert!(x >= prev && x - prev < 0.01, "at {k}: {prev} → {x}");
            prev = x;
        }
    }

    #[test]
    fn sampled_com_is_exact_at_samples_and_close_between() {
        use crate::mocap::{Clip, Skeleton};
        use glam::Quat;
        let skel = Skeleton {
            end_sites: vec![(1, Vec3::new(0.0, -0.1, 0.0))],
            ..Skeleton::hip_and_leg()
        };
        let body = BodyModel::default_for(&skel);
        let n = 50;
        let clip = Clip {
            skeleton: std::sync::Arc::new(skel),
            frame_time: 1.0 / 120.0,
            root_translation: (0..n)
                .map(|f| Vec3::new(0.0, 1.0, f as f32 * 0.01))
                .collect(),
            rotations: (0..n)
                .flat_map(|f| [Quat::IDENTITY, Quat::from_rotation_x(0.01 * f as f32)])
                .collect(),
            translations: None,
        };
        let exact = com_path(&body, &clip);
        let step = sample_step(clip.frame_time);
        assert_eq!(step, 8);
        let fast = com_path_sampled(&body, &clip, step);
        assert_eq!(fast.len(), n);
        for f in 0..n {
            let e = (fast[f] - exact[f]).length();
            let tol = if f % step == 0 || f == n - 1 {
                1e-6
            } else {
                1e-3
            };
            assert!(e <= tol, "frame {f}: {e} m");
        }
    }

    #[test]
    fn offsets_are_horizontal_along_the_impulse() {
        let cfg = ResponseConfig::default();
        let o = cfg.offsets(Vec3::new(0.0, -50.0, 20.0), 70.0, 0.1, 1.0 / 30.0, 31);
        assert_eq!(o[0], Vec3::ZERO);
        assert!(
            o[30].z > 0.05 && o[30].x == 0.0 && o[30].y == 0.0,
            "{}",
            o[30]
        );
    }

    #[test]
    fn a_deviation_keeps_its_side_of_the_push() {
        // The event pushed towards +X and drifted 10 cm to +Z: to its push's right (its left
        // is up × +X = −Z). This push goes towards +Z, whose right is −X (its left, up × +Z, is
        // +X); along the event's push (0.3 m) nothing is kept; scaled by 2.
        let pushed = [Vec3::ZERO, Vec3::new(0.3, 0.0, 0.1)];
        let twin = [Vec3::ZERO, Vec3::ZERO];
        let d = across_deviation(&pushed, &twin, Vec3::X, Vec3::Z, 2.0);
        assert_eq!(d[0], Vec3::ZERO);
        assert!(
            (d[1] - Vec3::new(-0.2, 0.0, 0.0)).length() < 1e-6,
            "{}",
            d[1]
        );
    }
}
