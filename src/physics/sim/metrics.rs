//! Measures of a simulated clip against its capture: joint position error, COM deviation.

use glam::Vec3;

use crate::mocap::{Clip, kinematics};

/// Mean per-joint position error (m) between two clips of the same skeleton over their common
/// frames, every joint counted (the copies of massless joints too).
pub fn mpjpe(a: &Clip, b: &Clip) -> f32 {
    let frames = a.frames().min(b.frames());
    if frames == 0 {
        return 0.0;
    }
    let (pa, pb) = (
        kinematics::forward_kinematics(a),
        kinematics::forward_kinematics(b),
    );
    let n = pa.joints;
    let sum: f32 = (0..frames * n)
        .map(|k| (pa.positions[k] - pb.positions[k]).length())
        .sum();
    sum / (frames * n) as f32
}

/// Per-frame mean joint position error (m) between two clips.
pub fn per_frame_error(a: &Clip, b: &Clip) -> Vec<f32> {
    let frames = a.frames().min(b.frames());
    let (pa, pb) = (
        kinematics::forward_kinematics(a),
        kinematics::forward_kinematics(b),
    );
    let n = pa.joints;
    (0..frames)
        .map(|f| {
            (0..n)
                .map(|j| (pa.position(f, j) - pb.position(f, j)).length())
                .sum::<f32>()
                / n as f32
        })
        .collect()
}

/// Largest distance (m) between two COM trajectories from frame `from` on.
pub fn peak_deviation(a: &[Vec3], b: &[Vec3], from: usize) -> f32 {
    a.iter()
        .zip(b)
        .skip(from)
        .map(|(x, y)| (*x - *y).length())
        .fold(0.0, f32::max)
}

/// Whole-body COM (m) of a clip at every frame, from the body model's segments.
pub fn com_path(clip: &Clip, body: &crate::physics::body::BodyModel) -> Vec<Vec3> {
    let poses = kinematics::forward_kinematics(clip);
    crate::physics::momentum::whole_body(body, &poses, clip.frame_time).com
}

/// Largest horizontal distance (m) between two COM trajectories from frame `from` on: how far
/// a push moved the body off its captured path over the ground.
pub fn peak_horizontal_deviation(a: &[Vec3], b: &[Vec3], from: usize) -> f32 {
    a.iter()
        .zip(b)
        .skip(from)
        .map(|(x, y)| {
            let d = *x - *y;
            (d.x * d.x + d.z * d.z).sqrt()
        })
        .fold(0.0, f32::max)
}
