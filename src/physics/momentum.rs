//! Angular momentum: per joint (the paper's eq. 1 and 4), whole-body about the centre of mass
//! (for physics checks), sampling on a fixed time grid, and the impulse model (eq. 5–7).

use glam::{Mat3, Quat, Vec3};

use super::body::BodyModel;
use crate::mocap::kinematics::{self, GlobalPoses, Heading};

/// The paper's sampling interval: every 20 frames at 120 Hz = 1/6 s.
pub const SAMPLE_INTERVAL: f32 = 1.0 / 6.0;
/// The paper's number of samples compared per match (eq. 8): 10 samples, 1.5 s after the first.
pub const SAMPLES_PER_MATCH: usize = 10;

/// Angular momentum of every joint's segment about the joint, world frame, kg·m²/s:
/// L_j = I_j ω_j with I_j the segment's inertia about its joint, rotated to the world, and ω_j
/// the angular velocity of the joint's global orientation. `angular_velocity` comes from
/// [`kinematics::angular_velocities`].
pub fn joint_momenta(
    body: &BodyModel,
    poses: &GlobalPoses,
    angular_velocity: &[Vec3],
) -> Vec<Vec3> {
    let n = poses.joints;
    let local: Vec<Mat3> = body.segments.iter().map(|s| s.inertia_local(0.0)).collect();
    let mut out = vec![Vec3::ZERO; poses.positions.len()];
    for f in 0..poses.frames() {
        for j in 0..n {
            if body.segments[j].mass <= 0.0 {
                continue;
            }
            let k = f * n + j;
            // R I Rᵀ ω, as R (I (Rᵀ ω)): two rotations instead of two 3×3 products.
            let r = poses.orientations[k];
            out[k] = r * (local[j] * (r.conjugate() * angular_velocity[k]));
        }
    }
    out
}

/// R I Rᵀ: an inertia tensor from a segment's frame to the world.
pub fn world_inertia(local: Mat3, rot: Quat) -> Mat3 {
    let r = Mat3::from_quat(rot);
    r * local * r.transpose()
}

/// Expresses per-frame, per-joint world vectors in each frame's heading frame.
pub fn in_heading_frame(values: &[Vec3], joints: usize, headings: &[Heading]) -> Vec<Vec3> {
    values
        .chunks_exact(joints)
        .zip(headings)
        .flat_map(|(row, h)| row.iter().map(move |v| h.to_local_dir(*v)))
        .collect()
}

/// A per-joint series resampled on a fixed time grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Samples {
    /// Seconds between samples.
    pub interval: f32,
    /// Time (s) of the first sample, from the clip's first frame.
    pub start: f32,
    pub joints: usize,
    /// `values[s * joints + j]`.
    pub values: Vec<Vec3>,
}

impl Samples {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.values.len().checked_div(self.joints).unwrap_or(0)
    }
    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }
    /// The values of sample `s`.
    pub fn sample(&self, s: usize) -> &[Vec3] {
        &self.values[s * self.joints..(s + 1) * self.joints]
    }
}

/// Resamples a per-frame series (frame time `dt`) every `interval` seconds from `start` (s),
/// linearly between frames, as long as the series lasts (at most `max` samples).
pub fn resample(
    values: &[Vec3],
    joints: usize,
    dt: f32,
    start: f32,
    interval: f32,
    max: usize,
) -> Samples {
    let frames = values.len().checked_div(joints).unwrap_or(0);
    let mut out = Vec::new();
    for (f0, f1, a) in sample_frames(frames, dt, start, interval, max) {
        for j in 0..joints {
            out.push(values[f0 * joints + j].lerp(values[f1 * joints + j], a));
        }
    }
    Samples {
        interval,
        start,
        joints,
        values: out,
    }
}

/// Where each sample of a series of `frames` frames (frame time `dt`) falls, every `interval`
/// seconds from `start`, as long as the series lasts (at most `max`): the two frames it lies
/// between and the weight of the second.
fn sample_frames(
    frames: usize,
    dt: f32,
    start: f32,
    interval: f32,
    max: usize,
) -> impl Iterator<Item = (usize, usize, f32)> {
    let ok = frames > 0 && interval > 0.0 && dt > 0.0;
    let last = frames.saturating_sub(1) as f32 * dt;
    (0..if ok { max } else { 0 })
        .map(move |s| start + s as f32 * interval)
        .take_while(move |&t| t <= last + 1e-4 && t >= -1e-4)
        .map(move |t| {
            let x = (t / dt).clamp(0.0, (frames - 1) as f32);
            let f0 = x.floor() as usize;
            (f0, (f0 + 1).min(frames - 1), x.fract())
        })
}

/// Whole-body quantities per frame, for physics checks and the perturbation detector.
#[derive(Clone, Debug, Default)]
pub struct WholeBody {
    /// Centre of mass (m).
    pub com: Vec<Vec3>,
    /// COM velocity (m/s).
    pub com_velocity: Vec<Vec3>,
    /// COM acceleration (m/s²), second central difference.
    pub com_acceleration: Vec<Vec3>,
    /// Linear momentum Σ mᵢ vᵢ (kg·m/s).
    pub linear_momentum: Vec<Vec3>,
    /// Angular momentum about the COM, Σ (Iᵢ ωᵢ + mᵢ (cᵢ − c) × (vᵢ − v)) (kg·m²/s).
    pub angular_momentum: Vec<Vec3>,
}

/// Computes [`WholeBody`] for a clip's global poses (frame time `dt`).
pub fn whole_body(body: &BodyModel, poses: &GlobalPoses, dt: f32) -> WholeBody {
    let n = poses.joints;
    let frames = poses.frames();
    let massive: Vec<usize> = body.massive_joints().collect();
    // Segment COMs per frame (only massive joints, packed).
    let m = massive.len();
    let mut seg_com = Vec::with_capacity(frames * m);
    for f in 0..frames {
        for &j in &massive {
            seg_com.push(body.segments[j].com_world(poses.position(f, j), poses.orientation(f, j)));
        }
    }
    let seg_vel = kinematics::differentiate(&seg_com, m, dt);
    let omega = kinematics::angular_velocities(&poses.orientations, n, dt);
    let local: Vec<Mat3> = massive
        .iter()
        .map(|&j| body.segments[j].inertia_local(body.segments[j].com))
        .collect();
    let total = body.total_mass;
    let mut out = WholeBody::default();
    for f in 0..frames {
        let (mut c, mut p) = (Vec3::ZERO, Vec3::ZERO);
        for (k, &j) in massive.iter().enumerate() {
            let mj = body.segments[j].mass;
            c += seg_com[f * m + k] * mj;
            p += seg_vel[f * m + k] * mj;
        }
        c /= total;
        let v = p / total;
        let mut l = Vec3::ZERO;
        for (k, &j) in massive.iter().enumerate() {
            let mj = body.segments[j].mass;
            let i_world = world_inertia(local[k], poses.orientation(f, j));
            l += i_world * omega[f * n + j]
                + mj * (seg_com[f * m + k] - c).cross(seg_vel[f * m + k] - v);
        }
        out.com.push(c);
        out.com_velocity.push(v);
        out.linear_momentum.push(p);
        out.angular_momentum.push(l);
    }
    out.com_acceleration = kinematics::differentiate(&out.com_velocity, 1, dt);
    out
}

/// Change of angular momentum from an impulse (eq. 5): ΔL = r × F·Δt, with r from the pivot the
/// struck segment turns about (the struck joint's parent, or the whole-body COM for the root) to
/// the point where the force acts. Units: m, N, s → kg·m²/s.
pub fn impulse_delta_l(pivot: Vec3, point: Vec3, force: Vec3, duration: f32) -> Vec3 {
    (point - pivot).cross(force) * duration
}

/// Per-joint momenta of a whole clip in one call: FK, angular velocities, heading frame.
/// Returns (world momenta, heading-frame momenta, headings), each `frames × joints` but headings.
pub fn clip_momenta(
    body: &BodyModel,
    clip: &crate::mocap::Clip,
) -> (GlobalPoses, Vec<Vec3>, Vec<Heading>) {
    let poses = kinematics::forward_kinematics(clip);
    let omega = kinematics::angular_velocities(&poses.orientations, poses.joints, clip.frame_time);
    let world = joint_momenta(body, &poses, &omega);
    let headings = kinematics::headings(&clip.skeleton, &poses);
    let local = in_heading_frame(&world, poses.joints, &headings);
    (poses, local, headings)
}

/// Heading-frame joint momenta of `clip` sampled every `interval` seconds from `start` (at most
/// `max` samples): the same values as [`resample`] of [`clip_momenta`]'s, computed only on the
/// frames the samples need (each sample's two frames and their neighbours), so a short query
/// does not pay for the kinematics of every frame.
pub fn sampled_momenta(
    body: &BodyModel,
    clip: &crate::mocap::Clip,
    start: f32,
    interval: f32,
    max: usize,
) -> Samples {
    let rule = kinematics::HeadingRule::for_skeleton(&clip.skeleton);
    sampled_momenta_with(body, clip, &rule, start, interval, max)
}

/// [`sampled_momenta`] with the skeleton's heading rule already solved. The arithmetic is
/// [`clip_momenta`]'s, operation for operation, on the frames the samples need (the results are
/// bit-identical but for the sign of a zero), with no clip slices and no per-sample allocation.
pub fn sampled_momenta_with(
    body: &BodyModel,
    clip: &crate::mocap::Clip,
    rule: &kinematics::HeadingRule,
    start: f32,
    interval: f32,
    max: usize,
) -> Samples {
    let (frames, joints, dt) = (clip.frames(), clip.joints(), clip.frame_time);
    let local: Vec<Mat3> = body.segments.iter().map(|s| s.inertia_local(0.0)).collect();
    let mut l0 = vec![Vec3::ZERO; joints];
    let mut l1 = vec![Vec3::ZERO; joints];
    let mut values = Vec::with_capacity(max * joints);
    // Only the joints the momenta and the heading read are posed (the others stay unread).
    let posed = body.kinematic_joints(&clip.skeleton, &rule.joints());
    // The frames around every sample, f0 − 1 ..= f1 + 1 (f0 − 1 ..= f0 + 1 for a sample on a
    // frame: a = 0, most of them when the interval is a whole number of frames, needs that
    // frame's momenta alone), posed in one batch. `spans[s]`: sample s's first frame and where
    // it sits in the batch.
    let samples: Vec<(usize, usize, f32)> =
        sample_frames(frames, dt, start, interval, max).collect();
    let mut refs = Vec::with_capacity(4 * samples.len());
    let spans: Vec<(usize, usize)> = samples
        .iter()
        .map(|&(f0, f1, a)| {
            let lo = f0.saturating_sub(1);
            let hi = (if a == 0.0 { f0 } else { f1 } + 2).min(frames);
            let first = refs.len();
            refs.extend((lo..hi).map(|f| kinematics::FrameRef::of(clip, f)));
            (lo, first)
        })
        .collect();
    let mut pos = vec![Vec3::ZERO; refs.len() * joints];
    let mut rot = vec![Quat::IDENTITY; refs.len() * joints];
    kinematics::joint_poses_into(&clip.skeleton, &refs, &posed, &mut pos, &mut rot);
    for (&(f0, f1, a), &(lo, first)) in samples.iter().zip(&spans) {
        let on_frame = a == 0.0;
        // Heading-frame momenta at frame f: central differences (one-sided at the clip's
        // ends), as [`kinematics::angular_velocities`] and [`joint_momenta`] compute them.
        let at = |f: usize, out: &mut [Vec3]| {
            let (fa, fb) = (f.saturating_sub(1), (f + 1).min(frames - 1));
            let h = (fb - fa) as f32 * dt;
            let row = |g: usize| (first + g - lo) * joints;
            let (ra, rb, rf) = (row(fa), row(f), row(fb));
            let heading = Heading::of(rule, &pos[rb..rb + joints], &rot[rb..rb + joints]);
            let to_local = heading.rotation().conjugate();
            for j in 0..joints {
                let w = if body.segments[j].mass <= 0.0 {
                    Vec3::ZERO
                } else {
                    let omega = kinematics::angular_velocity(rot[ra + j], rot[rf + j], h);
                    let r = rot[rb + j];
                    r * (local[j] * (r.conjugate() * omega))
                };
                out[j] = to_local * w;
            }
        };
        at(f0, &mut l0);
        if on_frame {
            // The lerp's weight 0 gives l0 itself (up to the sign of a zero).
            values.extend_from_slice(&l0);
            continue;
        }
        at(f1, &mut l1);
        for j in 0..joints {
            values.push(l0[j].lerp(l1[j], a));
        }
    }
    Samples {
        interval,
        start,
        joints,
        values,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn impulse_is_a_cross_product() {
        let dl = impulse_delta_l(Vec3::ZERO, Vec3::Y, Vec3::Z * 100.0, 0.1);
        assert!((dl - Vec3::X * 10.0).length() < 1e-5, "{dl:?}");
    }

    #[test]
    fn resample_interpolates_and_stops_at_the_end() {
        let v: Vec<Vec3> = (0..31).map(|f| Vec3::splat(f as f32)).collect();
        let s = resample(&v, 1, 1.0 / 30.0, 0.0, SAMPLE_INTERVAL, 100);
        assert_eq!(s.len(), 7); // t = 0, 1/6, ..., 1 s
        assert!((s.sample(1)[0].x - 5.0).abs() < 1e-4);
        let s = resample(&v, 1, 1.0 / 30.0, 0.05, 0.5, 100);
        assert!((s.sample(0)[0].x - 1.5).abs() < 1e-4);
    }
}
