//! The file's up axis, and its conversion to recoil's one convention (Y up, right-handed).
//!
//! Most BVH files are Y-up, but some exporters write a Z-up world (the legs point along −Z in
//! the offsets and the root's Z channel is the hip height). A Z-up clip is turned into a Y-up
//! one by one rotation R (+Z → +Y) applied by conjugation: every offset, End Site and
//! translation becomes R·v and every local rotation R·q·R⁻¹, so forward kinematics gives R·p
//! for every joint and the rest pose is Y-up too (the role solver reads the rest pose).
//!
//! Detection ([`detect_up`]) reads the hierarchy, then the motion: the pelvis's largest branch
//! is the upper body and the leaves of its other branches are the feet; over a sample of
//! frames the upper body's centroid lies above the feet's, whatever the arms do (hands held
//! high when running, a T-pose's arm span as wide as the body is tall). The axis nearest to
//! that mean offset is up. No unit, body size or joint name enters.

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use super::clip::Clip;
use super::kinematics;

/// Which axis of the file points up.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UpAxis {
    /// Detect it from the rest pose and the motion ([`detect_up`]).
    #[default]
    Auto,
    /// +Y up (BVH's usual convention): nothing to do.
    Y,
    /// +Z up: converted to +Y up at load.
    Z,
    /// −Y up (a file lying upside down).
    NegY,
    /// +X up.
    X,
    /// −Z up.
    NegZ,
    /// −X up.
    NegX,
}

impl UpAxis {
    /// The file-space unit vector that points up.
    pub fn vector(self) -> Vec3 {
        match self {
            Self::Auto | Self::Y => Vec3::Y,
            Self::Z => Vec3::Z,
            Self::NegY => Vec3::NEG_Y,
            Self::X => Vec3::X,
            Self::NegZ => Vec3::NEG_Z,
            Self::NegX => Vec3::NEG_X,
        }
    }

    /// The axis whose vector is nearest to `v` (any length).
    pub fn nearest(v: Vec3) -> Self {
        let a = v.abs();
        if a.y >= a.x && a.y >= a.z {
            if v.y >= 0.0 { Self::Y } else { Self::NegY }
        } else if a.z >= a.x {
            if v.z >= 0.0 { Self::Z } else { Self::NegZ }
        } else if v.x >= 0.0 {
            Self::X
        } else {
            Self::NegX
        }
    }

    /// The rotation taking this axis to +Y (identity for Y and Auto).
    pub fn to_y_up(self) -> Quat {
        Quat::from_rotation_arc(self.vector(), Vec3::Y)
    }

    /// Name as the manifest and `inspect` write it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Y => "y",
            Self::Z => "z",
            Self::NegY => "neg_y",
            Self::X => "x",
            Self::NegZ => "neg_z",
            Self::NegX => "neg_x",
        }
    }
}

/// How sure a detection is: the share of the leaves' mean offset that lies along the chosen
/// axis (1 = exactly along it; below ~0.6 the skeleton gives little evidence).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct UpDetection {
    pub up: UpAxis,
    pub confidence: f32,
}

/// Detects the up axis of a clip in file space (see the module documentation).
pub fn detect_up(clip: &Clip) -> UpDetection {
    let skel = &clip.skeleton;
    let Some((upper, lower)) = body_halves(skel) else {
        return UpDetection {
            up: UpAxis::Y,
            confidence: 0.0,
        };
    };
    let tip = |pos: &[Vec3], rot: &[Quat], j: usize| {
        let end = skel.end_sites.iter().find(|(k, _)| *k == j);
        pos[j] + end.map_or(Vec3::ZERO, |(_, o)| rot[j] * *o)
    };
    let sample = |pos: &[Vec3], rot: &[Quat]| {
        let u = upper.iter().map(|&j| pos[j]).sum::<Vec3>() / upper.len() as f32;
        let l = lower.iter().map(|&j| tip(pos, rot, j)).sum::<Vec3>() / lower.len() as f32;
        u - l
    };
    let mut sum = Vec3::ZERO;
    let frames = clip.frames();
    let step = (frames / 60).max(1);
    for f in (0..frames).step_by(step) {
        let (pos, rot) = kinematics::frame_pose(clip, f);
        sum += sample(&pos, &rot);
    }
    if frames == 0 {
        let (pos, rot) =
            kinematics::global_pose(skel, Vec3::ZERO, &vec![Quat::IDENTITY; skel.len()]);
        sum = sample(&pos, &rot);
    }
    let up = UpAxis::nearest(sum);
    let confidence = if sum.length() > 0.0 {
        sum.dot(up.vector()) / sum.length()
    } else {
        0.0
    };
    UpDetection { up, confidence }
}

/// The body's two halves from the hierarchy alone: below the pelvis (the first joint from the
/// root with several children) hang the legs and the spine; the branch holding the most
/// joints is the upper body (spine, arms, head, fingers), the leaves of the others are the
/// feet. In any pose a body stands in, the upper body is above the feet.
fn body_halves(skel: &crate::mocap::Skeleton) -> Option<(Vec<usize>, Vec<usize>)> {
    let children = skel.children();
    let mut pelvis = 0;
    while children[pelvis].len() == 1 {
        pelvis = children[pelvis][0];
    }
    if children[pelvis].len() < 2 {
        return None;
    }
    let subtree = |j: usize| {
        let mut out = vec![j];
        let mut i = 0;
        while i < out.len() {
            out.extend(children[out[i]].iter().copied());
            i += 1;
        }
        out
    };
    let mut branches: Vec<Vec<usize>> = children[pelvis].iter().map(|&c| subtree(c)).collect();
    branches.sort_by_key(|b| std::cmp::Reverse(b.len()));
    let upper = branches[0].clone();
    let lower: Vec<usize> = branches[1..]
        .iter()
        .flatten()
        .copied()
        .filter(|&j| children[j].is_empty())
        .collect();
    (!lower.is_empty()).then_some((upper, lower))
}

/// Rotates a clip's whole world by `r` (by conjugation, see the module documentation).
pub fn rotate_world(clip: &mut Clip, r: Quat) {
    if r.abs_diff_eq(Quat::IDENTITY, 1e-7) {
        return;
    }
    let skel = std::sync::Arc::make_mut(&mut clip.skeleton);
    skel.offsets.iter_mut().for_each(|o| *o = r * *o);
    skel.end_sites.iter_mut().for_each(|(_, o)| *o = r * *o);
    let inv = r.conjugate();
    clip.rotations
        .iter_mut()
        .for_each(|q| *q = (r * *q * inv).normalize());
    clip.root_translation.iter_mut().for_each(|t| *t = r * *t);
    if let Some(t) = &mut clip.translations {
        t.iter_mut().for_each(|v| *v = r * *v);
    }
}

/// Makes a clip Y-up: detects the axis when `up` is [`UpAxis::Auto`], then rotates. Returns
/// the axis the file had.
pub fn make_y_up(clip: &mut Clip, up: UpAxis) -> UpAxis {
    let up = match up {
        UpAxis::Auto => detect_up(clip).up,
        u => u,
    };
    rotate_world(clip, up.to_y_up());
    up
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mocap::{Channel, Skeleton};
    use std::sync::Arc;

    /// A stick figure: pelvis, two legs down, a spine and head up, two arms sideways.
    fn figure(up: Vec3, side: Vec3) -> Clip {
        let down = -up;
        let offsets = vec![
            up * 0.9,
            side * 0.1 + down * 0.05,
            down * 0.45,
            down * 0.45,
            -side * 0.1 + down * 0.05,
            down * 0.45,
            down * 0.45,
            up * 0.5,
            up * 0.2,
            side * 0.2,
            side * 0.3,
            -side * 0.2,
            -side * 0.3,
        ];
        let parents = vec![
            None,
            Some(0),
            Some(1),
            Some(2),
            Some(0),
            Some(4),
            Some(5),
            Some(0),
            Some(7),
            Some(7),
            Some(9),
            Some(7),
            Some(11),
        ];
        let n = offsets.len();
        Clip {
            skeleton: Arc::new(Skeleton {
                names: (0..n).map(|i| format!("j{i}")).collect(),
                parents,
                offsets,
                end_sites: vec![],
                channels: vec![vec![Channel::Xrotation]; n],
                reference: None,
            }),
            frame_time: 1.0 / 30.0,
            root_translation: vec![up * 0.95; 3],
            rotations: vec![Quat::IDENTITY; n * 3],
            translations: None,
        }
    }

    #[test]
    fn detects_every_axis_and_converts_to_y_up() {
        for (up, side) in [
            (Vec3::Y, Vec3::X),
            (Vec3::Z, Vec3::X),
            (Vec3::NEG_Z, Vec3::Y),
            (Vec3::X, Vec3::Z),
        ] {
            let mut c = figure(up, side);
            let d = detect_up(&c);
            assert_eq!(d.up.vector(), up, "{up}: {d:?}");
            assert!(d.confidence > 0.9, "{d:?}");
            make_y_up(&mut c, UpAxis::Auto);
            let p = kinematics::frame_positions(&c, 0);
            // The feet (joints 3 and 6) end at the ground, the head above the pelvis.
            assert!(p[3].y.abs() < 1e-5 && p[6].y.abs() < 1e-5, "{up}: {p:?}");
            assert!(p[8].y > p[0].y + 0.6, "{up}: {p:?}");
            assert_eq!(detect_up(&c).up, UpAxis::Y);
        }
    }
}
