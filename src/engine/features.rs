//! Pose features at a frame, motion-matching style: the root's velocity and the feet, hands and
//! head relative to the root with their velocities, all in the heading frame (metres; velocities
//! × 0.1 s, so a feature is "where it is" and "where it will be in 0.1 s"). They add the phase
//! of the motion (which foot is down, where the arms swing) to the momentum similarity of eq. 8,
//! which alone hardly sees it.

use super::Rig;
use crate::mocap::Clip;
use crate::mocap::kinematics::{FrameRef, Heading, joint_poses_into};
use crate::physics::sim::{capture_point, pendulum_omega};
use glam::{Quat, Vec3};

/// Seconds a velocity is scaled by, so velocities and positions weigh alike.
pub const VELOCITY_HORIZON: f32 = 0.1;

/// The features of `clip` at frame `f` (clamped into the clip); empty for a one-frame clip.
pub fn pose_features(clip: &Clip, f: usize) -> Vec<f32> {
    pose_features_with(&Rig::of(&clip.skeleton), clip, f)
}

/// [`pose_features`] with the skeleton's roles already solved.
pub fn pose_features_with(rig: &Rig, clip: &Clip, f: usize) -> Vec<f32> {
    pose_features_heading(rig, clip, f).map_or_else(Vec::new, |(v, _)| v)
}

/// [`pose_features_with`] and the heading at the (clamped) frame; `None` for a one-frame clip.
pub fn pose_features_heading(rig: &Rig, clip: &Clip, f: usize) -> Option<(Vec<f32>, Heading)> {
    if clip.frames() < 2 {
        return None;
    }
    let f = f.clamp(1, clip.frames() - 1);
    // The two frames, only the joints the features and the heading read.
    let n = clip.joints();
    let (mut pos, mut rot) = (vec![Vec3::ZERO; 2 * n], vec![Quat::IDENTITY; 2 * n]);
    let refs = [FrameRef::of(clip, f - 1), FrameRef::of(clip, f)];
    joint_poses_into(
        &clip.skeleton,
        &refs,
        &rig.feature_posed,
        &mut pos,
        &mut rot,
    );
    let (p0, p1) = pos.split_at(n);
    let h = Heading::of(&rig.heading, p1, &rot[n..]);
    let dt = clip.frame_time;
    let root_v = (p1[0] - p0[0]) / dt;
    // Room for the motion library's two past root positions after them.
    let mut out = Vec::with_capacity(3 + 6 * rig.feature_joints.len() + 4);
    out.extend(h.to_local_dir(root_v * VELOCITY_HORIZON).to_array());
    for &j in &rig.feature_joints {
        let p = p1[j] - p1[0];
        let v = (p1[j] - p0[j]) / dt;
        out.extend(h.to_local_dir(p).to_array());
        out.extend(h.to_local_dir(v * VELOCITY_HORIZON).to_array());
    }
    Some((out, h))
}

/// Floats of [`balance_features`].
pub const BALANCE_FEATURES: usize = 6;

/// Weight of the capture point against the feet beside the push's own share in
/// [`balance_features`] (chosen with the balance weight on the second sample database, seed 2;
/// at weight 20, 0, 0.3 and 1 gave ours 9.96, 9.97 and 10.07 cm and layered on the base capture
/// 4.91, 4.71 and 4.76 cm).
const FOOT_SHARE: f32 = 0.3;

/// Where a push leaves the body's balance, from its pose features ([`pose_features_with`]) and
/// the push's velocity change `dv` (m/s, heading frame): the capture point of the inverted
/// pendulum of leg length ℓ once the push has acted, `(v + Δv)·√(ℓ/g)` from the root, relative
/// to each foot (left, right; x and z; weighed by `FOOT_SHARE`), and the push's own share
/// `Δv·√(ℓ/g)`; all over ℓ, so bodies of any size that move alike compare alike. Whether a push
/// is swayed off, stepped out or ends in a fall depends on how far it moves that point and
/// where the point falls against the feet, which the momenta's directions of eq. 8 do not see.
/// `None` when the rig has no two feet or the features are of another layout.
pub fn balance_features(rig: &Rig, pose: &[f32], dv: Vec3) -> Option<[f32; BALANCE_FEATURES]> {
    let [l, r] = rig.feature_feet?;
    if pose.len() < 3 + 6 * rig.feature_joints.len() || rig.leg_length <= 0.0 {
        return None;
    }
    let leg = rig.leg_length;
    let omega = pendulum_omega(leg);
    let v = Vec3::from_slice(&pose[0..3]) / VELOCITY_HORIZON;
    // Relative to the root (features are root-relative).
    let cp = capture_point(Vec3::ZERO, v + dv, omega);
    let foot = |k: usize| Vec3::from_slice(&pose[3 + 6 * k..6 + 6 * k]);
    let (from_l, from_r) = (cp - foot(l), cp - foot(r));
    let push = capture_point(Vec3::ZERO, dv, omega);
    let c = FOOT_SHARE;
    Some(
        [
            c * from_l.x,
            c * from_l.z,
            c * from_r.x,
            c * from_r.z,
            push.x,
            push.z,
        ]
        .map(|x| x / leg),
    )
}

/// Squared distance of two feature vectors (m²); infinite when their lengths differ (different
/// skeleton kinds) or either is empty.
pub fn distance2(a: &[f32], b: &[f32]) -> f32 {
    if a.len() != b.len() || a.is_empty() {
        return f32::INFINITY;
    }
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A LAFAN1 walk, in metres.
    fn walk() -> Clip {
        let dir = crate::mocap::data_dir().expect("shared mocap (set RECOIL_MOCAP_DIR)");
        let mut clip =
            crate::mocap::bvh::read_file(dir.join("lafan1/segments/walk1_subject1_walk2.bvh"))
                .unwrap();
        clip.apply(&crate::mocap::LoadOptions::default());
        clip
    }

    #[test]
    fn the_balance_features_follow_the_push_and_not_the_body_size() {
        let clip = walk();
        let rig = Rig::of(&clip.skeleton);
        let f = 100;
        let pose = pose_features_with(&rig, &clip, f);
        let still = balance_features(&rig, &pose, Vec3::ZERO).unwrap();
        let dv = Vec3::new(0.6, 0.0, -0.3);
        let pushed = balance_features(&rig, &pose, dv).unwrap();
        let leg = rig.leg_length;
        let share = dv * (leg / crate::physics::sim::GRAVITY).sqrt() / leg;
        // The push's own share, and the capture point moved by it against both feet.
        assert_eq!(still[4..], [0.0, 0.0]);
        assert!((pushed[4] - share.x).abs() < 1e-6 && (pushed[5] - share.z).abs() < 1e-6);
        for k in [0, 2] {
            assert!((pushed[k] - still[k] - FOOT_SHARE * share.x).abs() < 1e-5);
            assert!((pushed[k + 1] - still[k + 1] - FOOT_SHARE * share.z).abs() < 1e-5);
        }
        // The same walk on a body twice the size, at the pace of equal Froude number
        // (positions ×2, times ×√2, so velocities ×√2), pushed by a Δv ×√2: the same features.
        let mut big = clip.clone();
        big.scale(2.0);
        big.frame_time *= 2f32.sqrt();
        let big_rig = Rig::of(&big.skeleton);
        let big_pose = pose_features_with(&big_rig, &big, f);
        let big_pushed = balance_features(&big_rig, &big_pose, dv * 2f32.sqrt()).unwrap();
        for (a, b) in pushed.iter().zip(&big_pushed) {
            assert!((a - b).abs() < 1e-4, "{pushed:?} against {big_pushed:?}");
        }
        // Features of another layout, or a rig without two feet, give none.
        assert!(balance_features(&rig, &pose[..10], dv).is_none());
        let mut legless = rig.clone();
        legless.feature_feet = None;
        assert!(balance_features(&legless, &pose, dv).is_none());
    }

    #[test]
    fn distance_needs_matching_lengths() {
        assert_eq!(distance2(&[1.0, 2.0], &[1.0, 0.0]), 4.0);
        assert!(distance2(&[1.0], &[1.0, 0.0]).is_infinite());
        assert!(distance2(&[], &[]).is_infinite());
    }
}
