//! Metrics of a synthesized continuation against the ground truth (both in the world frame,
//! same frame time, same skeleton kind).

use glam::{Quat, Vec3};

use crate::mocap::Clip;
use crate::mocap::kinematics::{self, quat_angle};
use crate::mocap::names::{self, Role};

/// Mean per-joint position error (cm) of root-relative joint positions, over the joints listed.
pub fn mpjpe_cm(a: &Clip, b: &Clip, joints: &[usize]) -> f32 {
    let (pa, pb) = (
        kinematics::forward_kinematics(a),
        kinematics::forward_kinematics(b),
    );
    let frames = pa.frames().min(pb.frames());
    let mut sum = 0.0f64;
    let mut n = 0usize;
    for f in 0..frames {
        let (ra, rb) = (pa.position(f, 0), pb.position(f, 0));
        for &j in joints {
            sum += ((pa.position(f, j) - ra) - (pb.position(f, j) - rb)).length() as f64;
            n += 1;
        }
    }
    if n == 0 {
        0.0
    } else {
        (sum / n as f64 * 100.0) as f32
    }
}

/// Mean root position error (cm).
pub fn root_error_cm(a: &Clip, b: &Clip) -> f32 {
    let frames = a.frames().min(b.frames());
    if frames == 0 {
        return 0.0;
    }
    let s: f32 = (0..frames)
        .map(|f| (a.root_translation[f] - b.root_translation[f]).length())
        .sum();
    s / frames as f32 * 100.0
}

/// Mean heading difference (degrees, 0–180) of two clips of one skeleton, frame by frame
/// ([`kinematics::frame_heading`]). [`mpjpe_cm`] compares root-relative positions in the world's
/// axes, so a body that faces another way is off in every joint: this says how much of an error
/// is the way the body faces.
pub fn heading_error_deg(a: &Clip, b: &Clip) -> f32 {
    let frames = a.frames().min(b.frames());
    if frames == 0 {
        return 0.0;
    }
    let rule = kinematics::HeadingRule::for_skeleton(&a.skeleton);
    let s: f32 = (0..frames)
        .map(|f| {
            let d = kinematics::frame_heading(&rule, a, f).yaw
                - kinematics::frame_heading(&rule, b, f).yaw;
            let d = d.rem_euclid(std::f32::consts::TAU);
            d.min(std::f32::consts::TAU - d)
        })
        .sum();
    (s / frames as f32).to_degrees()
}

/// Angular acceleration magnitudes (rad/s²) of every joint's local rotation, per frame.
fn angular_accelerations(clip: &Clip, joints: &[usize]) -> Vec<f32> {
    let dt = clip.frame_time;
    let n = clip.joints();
    let mut out = Vec::new();
    let omega = |f: usize, j: usize| {
        kinematics::angular_velocity(
            clip.rotations[f * n + j],
            clip.rotations[(f + 1) * n + j],
            dt,
        )
    };
    for f in 0..clip.frames().saturating_sub(2) {
        for &j in joints {
            out.push(((omega(f + 1, j) - omega(f, j)) / dt).length());
        }
    }
    out
}

/// The 99th percentile of a capture's joint angular accelerations (rad/s²).
pub fn accel_p99(clip: &Clip, joints: &[usize]) -> f32 {
    let mut a = angular_accelerations(clip, joints);
    if a.is_empty() {
        return 0.0;
    }
    a.sort_by(f32::total_cmp);
    a[(a.len() * 99 / 100).min(a.len() - 1)]
}

/// Peak joint angular acceleration (rad/s²) in the first `window` seconds of a clip, with the
/// frame before it prepended so the join itself is measured.
pub fn peak_accel(before: &[Quat], clip: &Clip, joints: &[usize], window: f32) -> f32 {
    let n = clip.joints();
    let frames = ((window / clip.frame_time).ceil() as usize + 2).min(clip.frames());
    let mut c = clip.slice(0, frames);
    let mut rot = before.to_vec();
    rot.extend_from_slice(&c.rotations);
    c.rotations = rot;
    c.root_translation.insert(0, c.root_translation[0]);
    debug_assert_eq!(c.rotations.len(), c.root_translation.len() * n);
    angular_accelerations(&c, joints)
        .into_iter()
        .fold(0.0, f32::max)
}

/// Foot joints of a skeleton.
pub fn feet(clip: &Clip) -> Vec<usize> {
    names::roles(&clip.skeleton)
        .iter()
        .enumerate()
        .filter(|(_, r)| matches!(r.0, Role::Foot | Role::Toe))
        .map(|(j, _)| j)
        .collect()
}

/// Foot sliding (cm): horizontal travel of foot joints while in contact (within `contact` m
/// above `ground`) in two consecutive frames, summed over feet and frames.
pub fn foot_skate_cm(clip: &Clip, feet: &[usize], ground: f32, contact: f32) -> f32 {
    let p = kinematics::forward_kinematics(clip);
    let mut slide = 0.0;
    for f in 1..p.frames() {
        for &j in feet {
            let (a, b) = (p.position(f - 1, j), p.position(f, j));
            if a.y < ground + contact && b.y < ground + contact {
                slide += Vec3::new(b.x - a.x, 0.0, b.z - a.z).length();
            }
        }
    }
    slide * 100.0
}

/// Lowest foot height of a clip (m): its ground level.
pub fn ground_level(clip: &Clip, feet: &[usize]) -> f32 {
    let p = kinematics::forward_kinematics(clip);
    let mut lo = f32::MAX;
    for f in 0..p.frames() {
        for &j in feet {
            lo = lo.min(p.position(f, j).y);
        }
    }
    if lo == f32::MAX { 0.0 } else { lo }
}

/// Largest rotation (rad) between two poses' local rotations.
pub fn max_joint_jump(a: &[Quat], b: &[Quat]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| quat_angle(*x, *y))
        .fold(0.0, f32::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    fn clip(frames: usize, spin: f32) -> Clip {
        let skel = crate::mocap::Skeleton {
            names: vec![
                "hip".into(),
                "lThigh".into(),
                "lShin".into(),
                "lFoot".into(),
            ],
            parents: vec![None, Some(0), Some(1), Some(2)],
            offsets: vec![
                Vec3::ZERO,
                Vec3::new(0.1, -0.1, 0.0),
                Vec3::new(0.0, -0.4, 0.0),
                Vec3::new(0.0, -0.4, 0.0),
            ],
            end_sites: vec![(3, Vec3::new(0.0, 0.0, 0.1))],
            channels: vec![vec![]; 4],
            reference: None,
        };
        let mut rotations = Vec::new();
        for f in 0..frames {
            rotations.extend([
                Quat::IDENTITY,
                Quat::from_rotation_x(spin * f as f32),
                Quat::IDENTITY,
                Quat::IDENTITY,
            ]);
        }
        Clip {
            skeleton: Arc::new(skel),
            frame_time: 0.1,
            root_translation: (0..frames)
                .map(|f| Vec3::new(f as f32 * 0.1, 0.9, 0.0))
                .collect(),
            rotations,
            translations: None,
        }
    }

    #[test]
    fn the_heading_error_is_the_turn_between_two_clips() {
        let a = clip(10, 0.0);
        assert!(heading_error_deg(&a, &a) < 1e-3);
        let mut b = a.clone();
        let turn = Quat::from_rotation_y(30f32.to_radians());
        let j = b.joints();
        for f in 0..b.frames() {
            b.rotations[f * j] = turn * b.rotations[f * j];
        }
        let e = heading_error_deg(&a, &b);
        assert!((e - 30.0).abs() < 0.1, "{e}");
        // Either way round.
        assert!((heading_error_deg(&b, &a) - 30.0).abs() < 0.1);

        // Both thighs: the heading is read from them (the rule of real skeletons), and a turn
        // of 200° is 160° the short way.
        let mut skel = (*a.skeleton).clone();
        skel.names.push("rThigh".into());
        skel.parents.push(Some(0));
        skel.offsets.push(Vec3::new(-0.1, -0.1, 0.0));
        skel.channels.push(vec![]);
        let legs = Arc::new(skel);
        assert!(matches!(
            kinematics::HeadingRule::for_skeleton(&legs),
            kinematics::HeadingRule::LeftRight { .. }
        ));
        let with_legs = |c: &Clip, turn: Quat| {
            let mut rotations = Vec::new();
            for f in 0..c.frames() {
                let mut r = c.frame_rotations(f).to_vec();
                r[0] = turn * r[0];
                r.push(Quat::IDENTITY);
                rotations.extend(r);
            }
            Clip {
                skeleton: legs.clone(),
                rotations,
                ..c.clone()
            }
        };
        let (a, c) = (
            with_legs(&a, Quat::IDENTITY),
            with_legs(&a, Quat::from_rotation_y(200f32.to_radians())),
        );
        let e = heading_error_deg(&a, &c);
        assert!((e - 160.0).abs() < 0.1, "{e}");
    }

    #[test]
    fn identical_clips_have_no_error_and_offsets_show() {
        let a = clip(10, 0.05);
        assert_eq!(mpjpe_cm(&a, &a, &[1, 2, 3]), 0.0);
        let mut b = a.clone();
        b.root_translation.iter_mut().for_each(|r| r.y += 0.02);
        assert!((root_error_cm(&a, &b) - 2.0).abs() < 1e-3);
        // Root-relative MPJPE ignores a root offset.
        assert!(mpjpe_cm(&a, &b, &[1, 2, 3]) < 1e-4);
        assert!(mpjpe_cm(&a, &clip(10, 0.1), &[1, 2, 3]) > 1.0);
    }

    #[test]
    fn constant_spin_has_no_acceleration_and_a_grounded_glide_skates() {
        let a = clip(10, 0.05);
        assert!(accel_p99(&a, &[1]) < 1e-2);
        let feet = feet(&a);
        assert_eq!(feet, vec![3]);
        let g = ground_level(&a, &feet);
        // The root glides 10 cm a frame with the foot down: 9 steps of ~10 cm.
        let s = foot_skate_cm(&clip(10, 0.0), &feet, g, 0.05);
        assert!((s - 90.0).abs() < 1.0, "{s}");
    }
}
