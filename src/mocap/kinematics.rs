//! Forward kinematics, velocities and the heading frame.
//!
//! One forward pass per frame: joints are depth-first, so every parent is done before its
//! children. Positions are in metres (world frame, Y up) once the clip is scaled.

use glam::{Quat, Vec3};

use super::clip::Clip;
use super::lanes::{LANES, QuatLanes, Vec3Lanes};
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

/// [`pose_into`] of several frames: frame `k` of `frames` goes to `pos[k·n..(k+1)·n]` and
/// `rot[k·n..(k+1)·n]` (n joints). The frames are posed [`LANES`] at a time, one per lane
/// ([`poses_visit`]); every lane's arithmetic is [`pose_into`]'s one frame at a time with glam,
/// so the results are the same.
pub fn poses_into(skel: &Skeleton, frames: &[FrameRef], pos: &mut [Vec3], rot: &mut [Quat]) {
    scatter(skel, frames, 0..skel.len(), pos, rot);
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
    scatter(skel, frames, joints.iter().copied(), pos, rot);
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

fn scatter(
    skel: &Skeleton,
    frames: &[FrameRef],
    joints: impl Iterator<Item = usize> + Clone,
    pos: &mut [Vec3],
    rot: &mut [Quat],
) {
    let n = skel.len();
    assert!(pos.len() >= frames.len() * n && rot.len() >= frames.len() * n);
    let mut put = |first: usize, k: usize, j: usize, p: Vec3, r: Quat| {
        let o = (first + k) * n + j;
        pos[o] = p;
        rot[o] = r;
    };
    match frames.len() {
        // One frame: no lanes to fill, glam's products one joint after another.
        0 => {}
        1 => {
            let fr = &frames[0];
            let offsets = fr.translations.unwrap_or(&skel.offsets);
            let mut g = SINGLE_SCRATCH.take();
            g.clear();
            g.resize(n, (glam::Vec3A::ZERO, Quat::IDENTITY));
            for j in joints {
                g[j] = match skel.parents[j] {
                    None => (fr.root.into(), fr.rotations[j]),
                    Some(p) => {
                        let (pp, pr) = g[p];
                        (
                            pp + pr * glam::Vec3A::from(offsets[j]),
                            pr * fr.rotations[j],
                        )
                    }
                };
                put(0, 0, j, g[j].0.into(), g[j].1);
            }
            SINGLE_SCRATCH.set(g);
        }
        2..=4 => {
            let mut g = FK_SCRATCH4.take();
            fk_chunks::<4>(skel, frames, joints, &mut g, |first, used, j, p, r| {
                for k in 0..used {
                    put(first, k, j, p.get(k), r.get(k));
                }
            });
            FK_SCRATCH4.set(g);
        }
        _ => poses_visit(skel, frames, joints, |first, used, j, p, r| {
            for k in 0..used {
                put(first, k, j, p.get(k), r.get(k));
            }
        }),
    }
}

/// Forward kinematics of `frames`, [`LANES`] frames at a time, one per lane: for every chunk
/// of frames and every listed joint (ascending, closed under parents), `visit(first, used, j,
/// positions, orientations)` gets joint `j`'s global pose in frames `first .. first + used` of
/// `frames` (lanes past `used` hold nothing of use). Each lane is [`pose_into`]'s arithmetic
/// with glam ([`lanes`](super::lanes)); a caller that only sums the poses (the centre of mass)
/// reads them without a copy out.
pub fn poses_visit(
    skel: &Skeleton,
    frames: &[FrameRef],
    joints: impl Iterator<Item = usize> + Clone,
    visit: impl FnMut(usize, usize, usize, &Vec3Lanes, &QuatLanes),
) {
    // Taken out of its cell (not borrowed), so a visitor may pose frames of its own.
    let mut g = FK_SCRATCH.take();
    fk_chunks::<LANES>(skel, frames, joints, &mut g, visit);
    FK_SCRATCH.set(g);
}

/// Every joint's global pose of one chunk of frames, one frame per lane.
type LaneScratch<const N: usize> = (Vec<Vec3Lanes<N>>, Vec<QuatLanes<N>>);

fn fk_chunks<const N: usize>(
    skel: &Skeleton,
    frames: &[FrameRef],
    joints: impl Iterator<Item = usize> + Clone,
    (gp, gr): &mut LaneScratch<N>,
    mut visit: impl FnMut(usize, usize, usize, &Vec3Lanes<N>, &QuatLanes<N>),
) {
    let n = skel.len();
    gp.clear();
    gp.resize(n, Vec3Lanes::ZERO);
    gr.clear();
    gr.resize(n, QuatLanes::IDENTITY);
    let mut local = QuatLanes::IDENTITY;
    let mut offset = Vec3Lanes::ZERO;
    for (c, chunk) in frames.chunks(N).enumerate() {
        let at_rest = chunk.iter().all(|f| f.translations.is_none());
        for j in joints.clone() {
            for (k, fr) in chunk.iter().enumerate() {
                local.set(k, fr.rotations[j]);
            }
            let (p_done, p_rest) = gp.split_at_mut(j);
            let (r_done, r_rest) = gr.split_at_mut(j);
            let (p, r) = (&mut p_rest[0], &mut r_rest[0]);
            match skel.parents[j] {
                None => {
                    for (k, fr) in chunk.iter().enumerate() {
                        p.set(k, fr.root);
                    }
                    *r = local;
                }
                Some(parent) => {
                    if at_rest {
                        offset = Vec3Lanes::splat(skel.offsets[j]);
                    } else {
                        for (k, fr) in chunk.iter().enumerate() {
                            offset.set(k, fr.translations.unwrap_or(&skel.offsets)[j]);
                        }
                    }
                    let (pr, pp) = (&r_done[parent], &p_done[parent]);
                    pr.rotate_into(&offset, p);
                    p.add_assign(pp);
                    pr.mul_into(&local, r);
                }
            }
            visit(c * N, chunk.len(), j, p, r);
        }
    }
}

thread_local! {
    /// [`poses_visit`]'s poses of every joint, one chunk of frames.
    static FK_SCRATCH: std::cell::Cell<LaneScratch<LANES>> =
        const { std::cell::Cell::new((Vec::new(), Vec::new())) };
    /// The same for short batches (two to four frames) in four lanes.
    static FK_SCRATCH4: std::cell::Cell<LaneScratch<4>> =
        const { std::cell::Cell::new((Vec::new(), Vec::new())) };
    /// One frame's poses, joint by joint.
    static SINGLE_SCRATCH: std::cell::Cell<Vec<(glam::Vec3A, Quat)>> =
        const { std::cell::Cell::new(Vec::new()) };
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

/// [`global_rotations_into`] of the listed joints only (ascending, closed under parents:
/// [`with_ancestors`]); the other joints' slots of `g` are left as they were.
pub fn listed_rotations_into(skel: &Skeleton, local: &[Quat], joints: &[usize], g: &mut [Quat]) {
    for &j in joints {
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
    let frames: Vec<FrameRef> = (0..frames).map(|f| FrameRef::of(clip, f)).collect();
    poses_into(
        &clip.skeleton,
        &frames,
        &mut out.positions,
        &mut out.orientations,
    );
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
        match *self {
            Self::LeftRight { left, right } => left_right_yaw(positions[left], positions[right]),
            Self::RootZ => forward_yaw(orientations[0] * Vec3::Z),
        }
    }
}

/// [`HeadingRule::LeftRight`]'s heading angle from the left and right joints' positions.
fn left_right_yaw(left: Vec3, right: Vec3) -> f32 {
    forward_yaw((left - right).cross(Vec3::Y))
}

/// The heading angle (rad, about +Y; 0 faces +Z) of a forward direction; 0 when it is vertical.
fn forward_yaw(fwd: Vec3) -> f32 {
    if fwd.x.abs() + fwd.z.abs() < 1e-9 {
        return 0.0;
    }
    fwd.x.atan2(fwd.z)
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

/// The heading of frame `f` of `clip`: [`Heading::of`] its global pose, with only the joints
/// the rule reads posed (their chains from the root, glam's products in [`pose_into`]'s order,
/// so the same values).
pub fn frame_heading(rule: &HeadingRule, clip: &Clip, f: usize) -> Heading {
    let fr = FrameRef::of(clip, f);
    let skel = &clip.skeleton;
    // Global position of joint `j`, down its chain from the root.
    let chain = |j: usize| {
        let mut path = [0usize; 64];
        let (mut len, mut a) = (0, Some(j));
        while let Some(k) = a {
            if len == path.len() {
                return None;
            }
            path[len] = k;
            len += 1;
            a = skel.parents[k];
        }
        let offsets = fr.translations.unwrap_or(&skel.offsets);
        let root = path[len - 1];
        let (mut p, mut r) = (glam::Vec3A::from(fr.root), fr.rotations[root]);
        for &k in path[..len - 1].iter().rev() {
            p += r * glam::Vec3A::from(offsets[k]);
            r *= fr.rotations[k];
        }
        Some(Vec3::from(p))
    };
    let origin = Vec3::new(fr.root.x, 0.0, fr.root.z);
    let yaw = match *rule {
        HeadingRule::LeftRight { left, right } => match (chain(left), chain(right)) {
            (Some(l), Some(r)) => left_right_yaw(l, r),
            // A chain deeper than any capture's: the whole pose.
            _ => {
                let (pos, rot) = frame_pose(clip, f);
                rule.yaw(&pos, &rot)
            }
        },
        HeadingRule::RootZ => forward_yaw(fr.rotations[0] * Vec3::Z),
    };
    Heading { yaw, origin }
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

    /// One frame posed the plain way, joint after joint with glam's own products.
    fn glam_pose(skel: &Skeleton, fr: &FrameRef) -> (Vec<Vec3>, Vec<Quat>) {
        let n = skel.len();
        let (mut p, mut r) = (vec![glam::Vec3A::ZERO; n], vec![Quat::IDENTITY; n]);
        for j in 0..n {
            match skel.parents[j] {
                None => (p[j], r[j]) = (fr.root.into(), fr.rotations[j]),
                Some(a) => {
                    let off = fr.translations.unwrap_or(&skel.offsets)[j];
                    p[j] = p[a] + r[a] * glam::Vec3A::from(off);
                    r[j] = r[a] * fr.rotations[j];
                }
            }
        }
        (p.into_iter().map(Vec3::from).collect(), r)
    }

    /// A skeleton of these parents, joint `j` at `offset(j)` from its parent, no End Sites.
    fn chain_skeleton(parents: &[Option<usize>], offset: impl Fn(f32) -> Vec3) -> Skeleton {
        let n = parents.len();
        Skeleton {
            names: (0..n).map(|j| format!("j{j}")).collect(),
            parents: parents.to_vec(),
            offsets: (0..n).map(|j| offset(j as f32)).collect(),
            end_sites: vec![],
            channels: vec![vec![]; n],
            reference: None,
        }
    }

    #[test]
    fn frames_posed_in_lanes_are_each_frame_posed_alone() {
        // A branched chain of 9 joints, 19 frames (two full chunks of lanes and a part one),
        // every third frame with translations of its own.
        let parents = [
            None,
            Some(0),
            Some(1),
            Some(2),
            Some(0),
            Some(4),
            Some(1),
            Some(6),
            Some(7),
        ];
        let skel = chain_skeleton(&parents, |j| Vec3::new(0.1 * j, -0.2, 0.05 * (j % 3.0)));
        // One frame (glam alone), three (four lanes), nineteen (two chunks of eight and a part).
        for frames in [1, 3, 19] {
            check_lanes(&skel, frames);
        }
    }

    #[test]
    fn a_frames_heading_from_the_rules_chains_is_its_whole_poses() {
        // Thighs three and two joints down a branched chain, and the root's own axis.
        let parents = vec![None, Some(0), Some(1), Some(2), Some(0), Some(4)];
        let n = parents.len();
        let skel = chain_skeleton(&parents, |j| Vec3::new(0.13 * j - 0.3, -0.2, 0.04 * j));
        let frames = 12;
        let clip = Clip {
            skeleton: std::sync::Arc::new(skel),
            frame_time: 1.0 / 30.0,
            root_translation: (0..frames)
                .map(|f| Vec3::new(0.1 * f as f32, 0.9, 0.3))
                .collect(),
            rotations: (0..frames * n)
                .map(|i| Quat::from_euler(glam::EulerRot::YXZ, 0.3 * i as f32, 0.2, -0.1))
                .collect(),
            translations: None,
        };
        for rule in [
            HeadingRule::LeftRight { left: 3, right: 5 },
            HeadingRule::RootZ,
        ] {
            for f in 0..frames {
                let (pos, rot) = frame_pose(&clip, f);
                assert_eq!(
                    frame_heading(&rule, &clip, f),
                    Heading::of(&rule, &pos, &rot)
                );
            }
        }
    }

    fn check_lanes(skel: &Skeleton, frames: usize) {
        let n = skel.len();
        let rots: Vec<Quat> = (0..frames * n)
            .map(|i| {
                let a = i as f32 * 0.37;
                Quat::from_euler(glam::EulerRot::YXZ, a.sin(), (1.3 * a).cos(), 0.5 * a)
            })
            .collect();
        let trans: Vec<Vec3> = (0..frames * n)
            .map(|i| Vec3::new((i as f32 * 0.11).sin(), 0.3, (i as f32 * 0.07).cos()))
            .collect();
        let refs: Vec<FrameRef> = (0..frames)
            .map(|f| FrameRef {
                root: Vec3::new(f as f32 * 0.03, 0.9, -0.1 * f as f32),
                rotations: &rots[f * n..(f + 1) * n],
                translations: (f % 3 == 0).then(|| &trans[f * n..(f + 1) * n]),
            })
            .collect();
        let (mut pos, mut rot) = (
            vec![Vec3::ZERO; frames * n],
            vec![Quat::IDENTITY; frames * n],
        );
        poses_into(skel, &refs, &mut pos, &mut rot);
        // A subset of the joints leaves the others' slots alone.
        let (mut sp, mut sr) = (
            vec![Vec3::NAN; frames * n],
            vec![Quat::IDENTITY; frames * n],
        );
        let some = with_ancestors(skel, [3, 5]);
        assert_eq!(some, vec![0, 1, 2, 3, 4, 5]);
        joint_poses_into(skel, &refs, &some, &mut sp, &mut sr);
        let exact = cfg!(all(target_arch = "x86_64", not(target_feature = "fma")));
        for (f, fr) in refs.iter().enumerate() {
            let (p, r) = glam_pose(skel, fr);
            for j in 0..n {
                let (gp, gr) = (pos[f * n + j], rot[f * n + j]);
                if exact {
                    assert_eq!(gp, p[j], "frame {f} of {frames}, joint {j}");
                    assert_eq!(gr, r[j], "frame {f} of {frames}, joint {j}");
                } else {
                    assert!(gp.abs_diff_eq(p[j], 1e-5) && gr.abs_diff_eq(r[j], 1e-5));
                }
                if some.contains(&j) {
                    assert_eq!((sp[f * n + j], sr[f * n + j]), (gp, gr));
                } else {
                    assert!(sp[f * n + j].is_nan(), "joint {j} was not asked for");
                }
            }
        }
    }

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
