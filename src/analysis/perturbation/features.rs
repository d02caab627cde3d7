//! What a detection says about its push: where it lands (onset), how long it lasts, its
//! velocity change, impulse, direction and the struck segment.

use glam::Vec3;

use super::{Detection, DetectorConfig, NoiseLevel, Signals};
use crate::analysis::signal::horizontal;
use crate::labels::{Direction, Exertion, Strength};
use crate::mocap::Clip;
use crate::mocap::kinematics::GlobalPoses;
use crate::mocap::names::{Role, Side};
use crate::mocap::roles::RoleMap;
use crate::physics::body::BodyModel;

/// The detection at peak frame `f` of the statistic.
pub(super) fn features_at(
    clip: &Clip,
    body: &BodyModel,
    cfg: &DetectorConfig,
    s: &Signals,
    noise: &NoiseLevel,
    f: usize,
) -> Detection {
    let dt = clip.frame_time;
    let n = s.velocity.len();
    // Δv over the peak: where the statistic stays above half its height, widened by the
    // smoothing on each side, at most ±window.
    let (left, right) = half_height_extent(&s.accel, f);
    let pad = (cfg.smoothing / dt).round() as usize;
    let w = ((cfg.window / dt).round() as usize).max(1);
    let (a, b) = (
        f.saturating_sub((left + pad).min(w)),
        (f + (right + pad).min(w)).min(n - 1),
    );
    let heading = s.headings[f];
    let dv_world = s.velocity[b] - s.velocity[a];
    let delta_v = heading.to_local_dir(dv_world);
    let impulse = body.total_mass * horizontal(dv_world).length();
    let duration = (left + right + 1) as f32 * dt;
    let onset = if cfg.statistic.peaks_at_onset() {
        f
    } else {
        onset(&s.accel, f, left)
    };
    Detection {
        frame: onset,
        time: onset as f32 * dt,
        peak_frame: f,
        score: (s.accel[f] - noise.median) / noise.sigma,
        accel: s.com_accel[f],
        statistic: s.accel[f],
        direction: Direction::of_force(delta_v),
        impulse,
        strength: Strength::of_impulse(impulse, body.total_mass),
        exertion: struck_segment(clip, &s.roles, &s.poses, (a, b), dv_world),
        delta_v,
        duration,
        force: horizontal(delta_v) * (body.total_mass / duration),
    }
}

/// The steepest rise of `x` among the `left` frames before peak `f` and the peak itself: for a
/// push smoothed by the Gaussian, its start (ties go to the earlier frame).
fn onset(x: &[f32], f: usize, left: usize) -> usize {
    let rise = |k: usize| x[k] - x[k.saturating_sub(1)];
    (f - left..=f)
        .max_by(|&i, &j| rise(i).total_cmp(&rise(j)).then(j.cmp(&i)))
        .unwrap_or(f)
}

/// Frames before and after `f` where `x` stays above half of `x[f]`.
fn half_height_extent(x: &[f32], f: usize) -> (usize, usize) {
    let half = 0.5 * x[f];
    let left = (0..f).rev().take_while(|&i| x[i] > half).count();
    let right = (f + 1..x.len()).take_while(|&i| x[i] > half).count();
    (left, right)
}

/// The joint of an exertion point from the solved roles: the pelvis for the waist, the last
/// upper-spine joint (else lower spine) for the back, the upper arms for the shoulders.
pub fn exertion_joint(roles: &RoleMap, e: Exertion) -> Option<usize> {
    let last = |r: Role| roles.roles.iter().rposition(|&(x, _)| x == r);
    match e {
        Exertion::Waist => Some(roles.pelvis),
        Exertion::Back => last(Role::UpperSpine).or_else(|| last(Role::LowerSpine)),
        Exertion::LeftShoulder => roles.find(Role::UpperArm, Side::Left),
        Exertion::RightShoulder => roles.find(Role::UpperArm, Side::Right),
    }
}

/// Of the exertion joints, the one whose velocity change over frames `[a, b]` along the COM's
/// Δv is largest (the struck part moves first and most; waist when no other is found).
fn struck_segment(
    clip: &Clip,
    roles: &RoleMap,
    poses: &GlobalPoses,
    (a, b): (usize, usize),
    dv: Vec3,
) -> Exertion {
    let dir = horizontal(dv).normalize_or_zero();
    let dt = clip.frame_time;
    let vel = |f: usize, j: usize| {
        let (f0, f1) = (f.saturating_sub(1), (f + 1).min(poses.frames() - 1));
        (poses.position(f1, j) - poses.position(f0, j)) / ((f1 - f0).max(1) as f32 * dt)
    };
    Exertion::ALL
        .iter()
        .filter_map(|&e| {
            let j = exertion_joint(roles, e)?;
            Some((e, (vel(b, j) - vel(a, j)).dot(dir)))
        })
        .max_by(|x, y| x.1.total_cmp(&y.1))
        .map_or(Exertion::Waist, |(e, _)| e)
}
