//! Pose features at a frame, motion-matching style: the root's velocity and the feet, hands and
//! head relative to the root with their velocities, all in the heading frame (metres; velocities
//! × 0.1 s, so a feature is "where it is" and "where it will be in 0.1 s"). They add the phase
//! of the motion (which foot is down, where the arms swing) to the momentum similarity of eq. 8,
//! which alone hardly sees it.

use crate::mocap::Clip;
use crate::mocap::names::Role;

/// Seconds a velocity is scaled by, so velocities and positions weigh alike.
pub const VELOCITY_HORIZON: f32 = 0.1;

/// The features of `clip` at frame `f` (clamped into the clip); empty for a one-frame clip.
pub fn pose_features(clip: &Clip, f: usize) -> Vec<f32> {
    if clip.frames() < 2 {
        return vec![];
    }
    let f = f.clamp(1, clip.frames() - 1);
    let poses = crate::mocap::kinematics::forward_kinematics(&clip.slice(f - 1, f + 1));
    let h = super::heading_at(clip, f);
    let roles = crate::mocap::names::roles(&clip.skeleton);
    let dt = clip.frame_time;
    let root_v = (poses.position(1, 0) - poses.position(0, 0)) / dt;
    let mut out = Vec::with_capacity(3 + 6 * 5);
    out.extend(h.to_local_dir(root_v * VELOCITY_HORIZON).to_array());
    for j in
        (0..clip.joints()).filter(|&j| matches!(roles[j].0, Role::Foot | Role::Hand | Role::Head))
    {
        let p = poses.position(1, j) - poses.position(1, 0);
        let v = (poses.position(1, j) - poses.position(0, j)) / dt;
        out.extend(h.to_local_dir(p).to_array());
        out.extend(h.to_local_dir(v * VELOCITY_HORIZON).to_array());
    }
    out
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

    #[test]
    fn distance_needs_matching_lengths() {
        assert_eq!(distance2(&[1.0, 2.0], &[1.0, 0.0]), 4.0);
        assert!(distance2(&[1.0], &[1.0, 0.0]).is_infinite());
        assert!(distance2(&[], &[]).is_infinite());
    }
}
