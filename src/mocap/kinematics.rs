//! Forward kinematics, velocities and the heading frame.
//!
//! One forward pass per frame: joints are depth-first, so every parent is done before its
//! children. Positions are in metres (world frame, Y up) once the clip is scaled.

use glam::{Quat, Vec3, Vec3A};

use super::clip::Clip;
use super::names::{self, Role, Side};
use super::skeleton::Skeleton;

/// Global positions and orientations of every joint of every frame, struct-of-arrays:
/// `positions[f * joints + j]`.
#[derive(Clone, Debug, Default)]
pub struct GlobalPoses {
    pub joints: usize,
    pub positions: Vec<Vec3>,
    pub orientations: Vec<Quat>,
}

impl GlobalPoses {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.positions.len().checked_div(self.joints).unwrap_or(0)
    }
    /// Positions of one frame.
    pub fn frame_positions(&self, f: usize) -> &[Vec3] {
        &self.positions[f * self.joints..(f + 1) * self.joints]
    }
    /// Orientations of one frame.
    pub fn frame_orientations(&self, f: usize) -> &[Quat] {
        &self.orientations[f * self.joints..(f + 1) * self.joints]
    }
    /// Position of joint `j` at frame `f`.
    pub fn position(&self, f: usize, j: usize) -> Vec3 {
        self.positions[f * self.joints + j]
    }
    /// Orientation of joint `j` at frame `f`.
    pub fn orientation(&self, f: usize, j: usize) -> Quat {
        self.orientations[f * self.joints + j]
    }
}

/// One frame of FK from raw arrays: local rotations, a root translation and (optionally) the
/// local translations of every joint. Writes global positions and orientations into `pos`, `rot`.
pub fn pose_into(
    skel: &Skeleton,
    root: Vec3,
    local_rot: &[Quat],
    local_trans: Option<&[Vec3]>,
    pos: &mut [Vec3],
    rot: &mut [Quat],
) {
    let frame = FrameRef {
        root,
        rotations: local_rot,
        translations: local_trans,
    };
    poses_into(skel, &[frame], pos, rot);
}

/// One frame for [`poses_into`]: root translation, local rotations and (optionally) the local
/// translations of every joint.
#[derive(Clone, Copy, Debug)]
pub struct FrameRef<'a> {
    pub root: Vec3,
    pub rotations: &'a [Quat],
    pub translations: Option<&'a [Vec3]>,
}

impl<'a> FrameRef<'a> {
    /// Frame `f` of `clip`.
    pub fn of(clip: &'a Clip, f: usize) -> Self {
        let n = clip.joints();
        FrameRef {
            root: clip.root_translation[f],
            rotations: clip.frame_rotations(f),
            translations: clip.translations.as_ref().map(|t| &t[f * n..(f + 1) * n]),
        }
    }
}

/// Frames [`poses_into`] works on side by side.
const FK_LANES: usize = 8;

/// [`pose_into`] of several frames: frame `k` of `frames` goes to `pos[k·n..(k+1)·n]` and
/// `rot[k·n..(k+1)·n]` (n joints). The arithmetic of every frame is [`pose_into`]'s, so the
/// results are bit-identical; the frames are only interleaved joint by joint, so that their
/// chains of dependent products (each joint waits for its parent) overlap in the CPU instead of
/// running one after another.
pub fn poses_into(skel: &Skeleton, frames: &[FrameRef], pos: &mut [Vec3], rot: &mut [Quat]) {
    fk_lanes(skel, frames, 0..skel.len(), pos, rot);
}

/// [`poses_into`] of the listed joints only (ascending, each joint's parent listed before it):
/// the other joints' slots of `pos` and `rot` are left as they were. The listed joints' results
/// are bit-identical to [`poses_into`]'s. For quantities that read a few joints of a large
/// skeleton (the centre of mass needs no finger).
pub fn joint_poses_into(
    skel: &Skeleton,
    frames: &[FrameRef],
    joints: &[usize],
    pos: &mut [Vec3],
    rot: &mut [Quat],
) {
    debug_assert!(
        joints.windows(2).all(|w| w[0] < w[1])
            && joints
                .iter()
                .all(|&j| skel.parents[j].is_none_or(|p| joints.binary_search(&p).is_ok())),
        "joints must be ascending and closed under parents"
    );
    fk_lanes(skel, frames, joints.iter().copied(), pos, rot);
}

/// The joints that `needed` reads, with every ancestor of theirs: ascending, closed under
/// parents ([`joint_poses_into`]'s list).
pub fn with_ancestors(skel: &Skeleton, needed: impl IntoIterator<Item = usize>) -> Vec<usize> {
    let mut keep = vec![false; skel.len()];
    for j in needed {
        let mut a = Some(j);
        while let Some(k) = a.filter(|&k| !keep[k]) {
            keep[k] = true;
            a = skel.parents[k];
        }
    }
    (0..skel.len()).filter(|&j| keep[j]).collect()
}

fn fk_lanes(
    skel: &Skeleton,
    frames: &[FrameRef],
    joints: impl Iterator<Item = usize> + Clone,
    pos: &mut [Vec3],
    rot: &mut [Quat],
) {
    let n = skel.len();
    assert!(pos.len() >= frames.len() * n && rot.len() >= frames.len() * n);
    // Positions a child reads back are kept as 16-byte `Vec3A`s: a 12-byte `Vec3` just written
    // is read back with a load that spans two stores, which the CPU cannot forward, and the
    // whole chain waits on it. The arithmetic is the same (glam turns `Quat * Vec3` into
    // `Quat * Vec3A`).
    FK_SCRATCH.with_borrow_mut(|g| {
        g.clear();
        g.resize(FK_LANES.min(frames.len()) * n, Vec3A::ZERO);
        for (c, chunk) in frames.chunks(FK_LANES).enumerate() {
            let base = c * FK_LANES * n;
            for j in joints.clone() {
                match skel.parents[j] {
                    None => {
                        for (k, fr) in chunk.iter().enumerate() {
                            let o = base + k * n;
                            g[k * n + j] = Vec3A::from(fr.root);
                            pos[o + j] = fr.root;
                            rot[o + j] = fr.rotations[j];
                        }
                    }
                    Some(p) => {
                        for (k, fr) in chunk.iter().enumerate() {
                            let o = base + k * n;
                            let offsets = fr.translations.unwrap_or(&skel.offsets);
                            let parent = rot[o + p];
                            let x = g[k * n + p] + parent * Vec3A::from(offsets[j]);
                            g[k * n + j] = x;
                            pos[o + j] = Vec3::from(x);
                            rot[o + j] = parent * fr.rotations[j];
                        }
                    }
                }
            }
        }
    });
}

thread_local! {
    /// [`poses_into`]'s positions, one batch of frames.
    static FK_SCRATCH: std::cell::RefCell<Vec<Vec3A>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Global orientations of one pose, without positions: `g[j] = g[parent] · local[j]`.
pub fn global_rotations_into(skel: &Skeleton, local: &[Quat], g: &mut [Quat]) {
    for j in 0..skel.len() {
        g[j] = match skel.parents[j] {
            None => local[j],
            Some(p) => g[p] * local[j],
        };
    }
}

/// Position of one joint from the global orientations of its ancestors (joints at their rest
/// offsets; the root at `root`): the offsets along its chain, each turned by its parent.
pub fn joint_position(skel: &Skeleton, root: Vec3, g: &[Quat], joint: usize) -> Vec3 {
    let mut p = root;
    let mut j = joint;
    while let Some(parent) = skel.parents[j] {
        p += g[parent] * skel.offsets[j];
        j = parent;
    }
    p
}

/// Global positions of frame `f`.
pub fn frame_positions(clip: &Clip, f: usize) -> Vec<Vec3> {
    frame_pose(clip, f).0
}

/// Global positions and orientations of one pose (root translation, local rotations, joints
/// at their rest offsets).
pub fn global_pose(skel: &Skeleton, root: Vec3, local: &[Quat]) -> (Vec<Vec3>, Vec<Quat>) {
    let n = skel.len();
    let (mut pos, mut rot) = (vec![Vec3::ZERO; n], vec![Quat::IDENTITY; n]);
    pose_into(skel, root, local, None, &mut pos, &mut rot);
    (pos, rot)
}

/// Global positions and orientations of frame `f`.
pub fn frame_pose(clip: &Clip, f: usize) -> (Vec<Vec3>, Vec<Quat>) {
    let n = clip.joints();
    let mut pos = vec![Vec3::ZERO; n];
    let mut rot = vec![Quat::IDENTITY; n];
    frame_pose_into(clip, f, &mut pos, &mut rot);
    (pos, rot)
}

/// [`frame_pose`] into caller-owned buffers (at least one slot per joint).
pub fn frame_pose_into(clip: &Clip, f: usize, pos: &mut [Vec3], rot: &mut [Quat]) {
    let n = clip.joints();
    let trans = clip.translations.as_ref().map(|t| &t[f * n..(f + 1) * n]);
    pose_into(
        &clip.skeleton,
        clip.root_translation[f],
        clip.frame_rotations(f),
        trans,
        pos,
        rot,
    );
}

/// Global poses of every frame of a clip.
pub fn forward_kinematics(clip: &Clip) -> GlobalPoses {
    let n = clip.joints();
    let frames = clip.frames();
    let mut out = GlobalPoses {
        joints: n,
        positions: vec![Vec3::ZERO; n * frames],
        orientations: vec![Quat::IDENTITY; n * frames],
    };
    for (f, (pos, rot)) in out
        .positions
        .chunks_exact_mut(n)
        .zip(out.orientations.chunks_exact_mut(n))
        .enumerate()
    {
        let trans = clip.translations.as_ref().map(|t| &t[f * n..(f + 1) * n]);
        pose_into(
            &clip.skeleton,
            clip.root_translation[f],
            clip.frame_rotations(f),
            trans,
            pos,
            rot,
        );
    }
    out
}

/// Central-difference derivative of a per-frame, per-joint series of vectors (one-sided at the
/// ends). `values[f * joints + j]`, result in units per second.
pub fn differentiate(values: &[Vec3], joints: usize, dt: f32) -> Vec<Vec3> {
    let frames = values.len().checked_div(joints).unwrap_or(0);
    let mut out = vec![Vec3::ZERO; values.len()];
    if frames < 2 {
        return out;
    }
    for f in 0..frames {
        let (a, b) = (f.saturating_sub(1), (f + 1).min(frames - 1));
        let h = (b - a) as f32 * dt;
        for j in 0..joints {
            out[f * joints + j] = (values[b * joints + j] - values[a * joints + j]) / h;
        }
    }
    out
}

/// Angular velocity (rad/s, world frame) that takes orientation `a` to `b` in `dt` seconds:
/// ω = 2·log(b·a⁻¹)/dt, taking the shorter way round.
///
/// With d = b·a⁻¹ = (v, w), w ≥ 0: ω = v · 2·atan2(|v|, w)/(|v|·dt). For the small rotations
/// between neighbouring frames (|v|/w < 0.1, under 11°) atan(x)/x is summed as its series
/// 1 − x²/3 + x⁴/5 − x⁶/7 (truncation < 1.2e-9, far below f32 precision), which needs neither
/// a square root nor an atan2; larger rotations take the exact path.
#[inline]
pub fn angular_velocity(a: Quat, b: Quat, dt: f32) -> Vec3 {
    let mut d = b * a.conjugate();
    if d.w < 0.0 {
        d = -d;
    }
    let v = Vec3::new(d.x, d.y, d.z);
    let s2 = v.length_squared();
    let w2 = d.w * d.w;
    if s2 < 0.01 * w2 {
        let x2 = s2 / w2;
        let series = 1.0 - x2 * (1.0 / 3.0 - x2 * (1.0 / 5.0 - x2 * (1.0 / 7.0)));
        return v * (2.0 * series / (d.w * dt));
    }
    let s = s2.sqrt();
    v * (2.0 * s.atan2(d.w) / (s * dt))
}

/// Angular velocities of every joint of every frame (world frame), by central differences of
/// the global orientations.
pub fn angular_velocities(orientations: &[Quat], joints: usize, dt: f32) -> Vec<Vec3> {
    let frames = orientations.len().checked_div(joints).unwrap_or(0);
    let mut out = vec![Vec3::ZERO; orientations.len()];
    if frames < 2 {
        return out;
    }
    for f in 0..frames {
        let (a, b) = (f.saturating_sub(1), (f + 1).min(frames - 1));
        let h = (b - a) as f32 * dt;
        for j in 0..joints {
            out[f * joints + j] = angular_velocity(
                orientations[a * joints + j],
                orientations[b * joints + j],
                h,
            );
        }
    }
    out
}

/// The angle (rad) between two orientations, accurate for small angles (unlike an acos of the
/// dot product in f32) and blind to the quaternion sign.
pub fn quat_angle(a: Quat, b: Quat) -> f32 {
    let d = b * a.conjugate();
    2.0 * Vec3::new(d.x, d.y, d.z).length().atan2(d.w.abs())
}

/// Which joints define the facing direction of a skeleton.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HeadingRule {
    /// Facing is perpendicular to the line from the right to the left joint (hips or shoulders).
    LeftRight { left: usize, right: usize },
    /// No left/right pair known: the root's local +Z axis, projected on the ground.
    RootZ,
}

impl HeadingRule {
    /// Picks the rule for a skeleton from its joint names: thighs first, then shoulders.
    pub fn for_skeleton(skel: &Skeleton) -> Self {
        let roles = names::roles(skel);
        for role in [Role::Thigh, Role::UpperArm] {
            let find = |side| (0..skel.len()).find(|&j| roles[j] == (role, side));
            if let (Some(left), Some(right)) = (find(Side::Left), find(Side::Right)) {
                return Self::LeftRight { left, right };
            }
        }
        Self::RootZ
    }

    /// The joints whose global pose [`Self::yaw`] reads.
    pub fn joints(&self) -> [usize; 2] {
        match *self {
            Self::LeftRight { left, right } => [left, right],
            Self::RootZ => [0, 0],
        }
    }

    /// Heading angle (rad, about +Y; 0 faces +Z) of one frame's global pose.
    pub fn yaw(&self, positions: &[Vec3], orientations: &[Quat]) -> f32 {
        let fwd = match *self {
            Self::LeftRight { left, right } => (positions[left] - positions[right]).cross(Vec3::Y),
            Self::RootZ => orientations[0] * Vec3::Z,
        };
        if fwd.x.abs() + fwd.z.abs() < 1e-9 {
            return 0.0;
        }
        fwd.x.atan2(fwd.z)
    }
}

/// The heading frame of a pose: rotation about +Y by the facing angle, origin under the root.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Heading {
    pub yaw: f32,
    /// Root position projected on the ground (y = 0).
    pub origin: Vec3,
}

impl Heading {
    /// The heading of one frame.
    pub fn of(rule: &HeadingRule, positions: &[Vec3], orientations: &[Quat]) -> Self {
        let r = positions[0];
        Self {
            yaw: rule.yaw(positions, orientations),
            origin: Vec3::new(r.x, 0.0, r.z),
        }
    }
    /// Rotation from heading frame to world.
    pub fn rotation(&self) -> Quat {
        Quat::from_rotation_y(self.yaw)
    }
    /// A world direction (velocity, momentum, force) expressed in the heading frame.
    pub fn to_local_dir(&self, v: Vec3) -> Vec3 {
        self.rotation().conjugate() * v
    }
    /// A heading-frame direction expressed in the world.
    pub fn to_world_dir(&self, v: Vec3) -> Vec3 {
        self.rotation() * v
    }
    /// A world point expressed in the heading frame.
    pub fn to_local_point(&self, p: Vec3) -> Vec3 {
        self.to_local_dir(p - self.origin)
    }
}

/// Heading of every frame.
pub fn headings(skel: &Skeleton, poses: &GlobalPoses) -> Vec<Heading> {
    let rule = HeadingRule::for_skeleton(skel);
    (0..poses.frames())
        .map(|f| Heading::of(&rule, poses.frame_positions(f), poses.frame_orientations(f)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::FRAC_PI_2;

    #[test]
    fn angular_velocity_recovers_constant_spin() {
        let w = Vec3::new(0.3, -1.2, 2.0);
        let dt = 1.0 / 120.0;
        let a = Quat::from_rotation_x(0.4);
        let b = Quat::from_scaled_axis(w * dt) * a;
        let got = angular_velocity(a, b, dt);
        assert!((got - w).length() < 1e-3, "{got:?} vs {w:?}");
        // Quaternion sign must not matter.
        let got = angular_velocity(a, -b, dt);
        assert!((got - w).length() < 1e-3, "{got:?} vs {w:?}");
    }

    #[test]
    fn angular_velocity_series_matches_the_exact_log() {
        // Across the switch between the series and the exact path, and at large angles.
        for angle in [1e-6f32, 1e-3, 0.05, 0.19, 0.2, 0.21, 0.5, 2.0, 3.1] {
            let axis = Vec3::new(0.3, -0.5, 0.8).normalize();
            let dt = 0.01;
            let a = Quat::from_rotation_y(0.7);
            let b = Quat::from_axis_angle(axis, angle) * a;
            let got = angular_velocity(a, b, dt);
            let want = axis * angle / dt;
            assert!(
                (got - want).length() <= 2e-6 * want.length() + 1e-5,
                "{angle}: {got:?} vs {want:?}"
            );
        }
        assert_eq!(
            angular_velocity(Quat::IDENTITY, Quat::IDENTITY, 0.1),
            Vec3::ZERO
        );
    }

    #[test]
    fn heading_to_local_undoes_yaw() {
        let h = Heading {
            yaw: FRAC_PI_2,
            origin: Vec3::new(1.0, 0.0, 2.0),
        };
        // Facing +X: the world +X direction is "forward" (+Z) in the heading frame.
        let v = h.to_local_dir(Vec3::X);
        assert!((v - Vec3::Z).length() < 1e-6, "{v:?}");
        assert!((h.to_world_dir(v) - Vec3::X).length() < 1e-6);
    }

    #[test]
    fn differentiate_is_exact_on_lines() {
        let v: Vec<Vec3> = (0..5).map(|f| Vec3::splat(f as f32 * 2.0)).collect();
        let d = differentiate(&v, 1, 0.5);
        assert!(d.iter().all(|x| (*x - Vec3::splat(4.0)).length() < 1e-6));
    }
}
