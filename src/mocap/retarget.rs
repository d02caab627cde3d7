//! Retargeting poses between two skeletons through their solved roles.
//!
//! Both skeletons are read in their reference pose ([`roles::reference_pose`]: the rest pose,
//! or a standing frame when the rest pose lays the bones on one axis), Y-up. Joints are paired
//! role to role (same role and side; within a role in chain order, aligned at the chain's end:
//! a four-joint spine's last joint pairs with a two-joint spine's last, and the extra joints of
//! the longer chain keep their local rotation). A pair gets one constant rotation M with
//! `G_target = G_source · M` for the global orientations:
//!
//! `M = R_s⁻¹ · Q · F · R_t`, where R are the joints' reference orientations, F turns the
//! target's reference facing onto the source's, and Q is the smallest rotation taking the
//! target's (turned) reference bone direction onto the source's. So in the reference pose
//! every target bone points where the source bone points (T-pose, A-pose and arms-down rests,
//! and differing local axis conventions, all reduce to that), and from there the target follows
//! the source's world-space rotation of each bone. Joints with no partner (fingers, twist bones,
//! helpers) keep their reference local rotation, or — going back to the source — the source's
//! last streamed local rotation.
//!
//! Sizes differ (a child's leg is half an adult's), so the pelvis's position is scaled by the
//! ratio of the leg lengths, target over source, about the world origin: a stride of the source
//! becomes a stride of the target's size and the pelvis stands at the target's own height, so
//! the target's feet stay on the source's floor and planted feet do not skate. Going back
//! divides by the same ratio, so there and back is exact.

use std::sync::Arc;

use glam::{Quat, Vec3};
use serde::Serialize;

use super::kinematics;
use super::names::{Role, Side};
use super::roles::{self, RoleMap};
use super::skeleton::Skeleton;

/// A role-to-role mapping from a source skeleton onto a target skeleton.
#[derive(Clone, Debug)]
pub struct Retarget {
    pub source: Arc<Skeleton>,
    pub target: Arc<Skeleton>,
    /// Per target joint: the source joint driving it and M (G_t = G_s · M).
    to_target: Vec<Option<(usize, Quat)>>,
    /// Per source joint: the target joint driving it and M' (G_s = G_t · M').
    to_source: Vec<Option<(usize, Quat)>>,
    source_ref: Vec<Quat>,
    target_ref: Vec<Quat>,
    source_pelvis: usize,
    target_pelvis: usize,
    /// Leg length of the target over the source's (1 when either has no legs).
    pub scale: f32,
    /// (source joint, target joint) names, for reports.
    pub pairs: Vec<(String, String)>,
    /// Share of the target's massive joints (not fingers, eyes or extras) that have a source.
    pub coverage: f32,
    pub warnings: Vec<String>,
}

/// Roles worth pairing: everything that carries a body segment.
fn pairable(r: Role) -> bool {
    !matches!(r, Role::Finger | Role::Eye | Role::Extra | Role::Unknown)
}

/// Joints of each (role, side), in index (depth-first, so chain) order.
fn groups(map: &RoleMap) -> Vec<((Role, Side), Vec<usize>)> {
    let mut out: Vec<((Role, Side), Vec<usize>)> = Vec::new();
    for (j, &r) in map.roles.iter().enumerate() {
        if !pairable(r.0) {
            continue;
        }
        match out.iter_mut().find(|g| g.0 == r) {
            Some(g) => g.1.push(j),
            None => out.push((r, vec![j])),
        }
    }
    out
}

/// Reference-pose bone direction of each joint (unit, world): towards its child along the body
/// (a centre joint's centre child — the pelvis's spine, not a hip; a limb joint's child of the
/// same side that is not a helper), else its End Site, else its parent's direction.
fn bone_dirs(skel: &Skeleton, map: &RoleMap, pos: &[Vec3], rot: &[Quat]) -> Vec<Vec3> {
    let children = skel.children();
    let mut dirs = vec![Vec3::Y; skel.len()];
    for j in 0..skel.len() {
        let (_, side) = map.roles[j];
        let along: Vec<usize> = children[j]
            .iter()
            .copied()
            .filter(|&c| map.roles[c].1 == side && pairable(map.roles[c].0))
            .collect();
        let cands = if along.is_empty() {
            &children[j]
        } else {
            &along
        };
        let child = cands
            .iter()
            .map(|&c| pos[c] - pos[j])
            .max_by(|a, b| a.length().total_cmp(&b.length()));
        let end = skel
            .end_sites
            .iter()
            .find(|(k, _)| *k == j)
            .map(|(_, o)| rot[j] * *o);
        let d = child.filter(|d| d.length() > 1e-6).or(end);
        dirs[j] = match (d.and_then(|d| d.try_normalize()), skel.parents[j]) {
            (Some(d), _) => d,
            (None, Some(p)) => dirs[p],
            (None, None) => Vec3::Y,
        };
    }
    dirs
}

impl Retarget {
    /// Pairs `source` onto `target` by their solved roles.
    pub fn new(source: Arc<Skeleton>, target: Arc<Skeleton>) -> Self {
        let (sm, tm) = (roles::solve(&source), roles::solve(&target));
        let (sp, sr) = roles::reference_pose(&source);
        let (tp, tr) = roles::reference_pose(&target);
        let (sd, td) = (
            bone_dirs(&source, &sm, &sp, &sr),
            bone_dirs(&target, &tm, &tp, &tr),
        );
        let facing = |m: &RoleMap| {
            if m.forward.length() > 0.5 {
                m.forward
            } else {
                Vec3::Z
            }
        };
        let f = Quat::from_rotation_arc(facing(&tm), facing(&sm));
        let m_of = |s: usize, t: usize| {
            let q = Quat::from_rotation_arc(f * td[t], sd[s]);
            (sr[s].conjugate() * q * f * tr[t]).normalize()
        };
        let (sg, tg) = (groups(&sm), groups(&tm));
        let mut to_target = vec![None; target.len()];
        let mut to_source = vec![None; source.len()];
        let mut pairs = Vec::new();
        for (key, tj) in &tg {
            let Some((_, sj)) = sg.iter().find(|g| g.0 == *key) else {
                continue;
            };
            // End-aligned along the chain: the last joints pair (they carry the chain's end
            // orientation); the longer side's extra first joints keep their local rotation.
            let n = tj.len().min(sj.len());
            for k in 0..n {
                let t = tj[tj.len() - n + k];
                let s = sj[sj.len() - n + k];
                to_target[t] = Some((s, m_of(s, t)));
                to_source[s] = Some((t, m_of(s, t).conjugate()));
                pairs.push((source.names[s].clone(), target.names[t].clone()));
            }
        }
        // The pelvis always pairs, whatever else is missing.
        if to_target[tm.pelvis].is_none() {
            pairs.push((
                source.names[sm.pelvis].clone(),
                target.names[tm.pelvis].clone(),
            ));
        }
        to_target[tm.pelvis] = Some((sm.pelvis, m_of(sm.pelvis, tm.pelvis)));
        to_source[sm.pelvis] = Some((tm.pelvis, m_of(sm.pelvis, tm.pelvis).conjugate()));
        let massive: Vec<usize> = (0..target.len())
            .filter(|&j| pairable(tm.roles[j].0))
            .collect();
        let covered = massive.iter().filter(|&&j| to_target[j].is_some()).count();
        let coverage = covered as f32 / massive.len().max(1) as f32;
        let scale = match (sm.leg_length(&source), tm.leg_length(&target)) {
            (Some(a), Some(b)) if a > 1e-3 && b > 1e-3 => b / a,
            _ => 1.0,
        };
        let mut warnings: Vec<String> = sm.warnings.clone();
        for (key, _) in &tg {
            if !sg.iter().any(|g| g.0 == *key) {
                warnings.push(format!(
                    "the client skeleton has no {:?}/{:?}; the database's keeps its reference pose",
                    key.0, key.1
                ));
            }
        }
        Self {
            source_ref: source
                .reference
                .clone()
                .unwrap_or_else(|| vec![Quat::IDENTITY; source.len()]),
            target_ref: target
                .reference
                .clone()
                .unwrap_or_else(|| vec![Quat::IDENTITY; target.len()]),
            source,
            target,
            to_target,
            to_source,
            source_pelvis: sm.pelvis,
            target_pelvis: tm.pelvis,
            scale,
            pairs,
            coverage,
            warnings,
        }
    }

    /// The same mapping for a target that will be used at the source's size (a session's
    /// database kind is scaled to the client's height by the engine): positions carry over one
    /// to one.
    pub fn at_source_size(mut self) -> Self {
        self.scale = 1.0;
        self
    }

    /// The target joint a source joint is paired with, if any.
    pub fn target_of(&self, source_joint: usize) -> Option<usize> {
        self.to_source
            .get(source_joint)
            .copied()
            .flatten()
            .map(|p| p.0)
    }

    /// The source joint a target joint is paired with, if any.
    pub fn source_of(&self, target_joint: usize) -> Option<usize> {
        self.to_target
            .get(target_joint)
            .copied()
            .flatten()
            .map(|p| p.0)
    }

    /// A source pose (root translation, local rotations) as a target pose.
    pub fn to_target(&self, root: Vec3, local: &[Quat]) -> (Vec3, Vec<Quat>) {
        let m = self.map_to_target(root, local);
        (m.root, m.local)
    }

    /// [`Self::to_target`], with the target's global orientations.
    pub fn map_to_target(&self, root: Vec3, local: &[Quat]) -> Mapped {
        self.map_to_target_from(root, &global_rotations(&self.source, local))
    }

    /// [`Self::map_to_target`] from the source pose's global orientations, for callers that
    /// computed them already.
    pub fn map_to_target_from(&self, root: Vec3, global: &[Quat]) -> Mapped {
        map(
            (&self.source, self.source_pelvis),
            (&self.target, self.target_pelvis),
            &self.to_target,
            &self.target_ref,
            (root, global, self.scale),
            None,
        )
    }

    /// A target pose as a source pose. Source joints with no partner take their local rotation
    /// from `keep` (the client's last streamed pose) when given, else the reference.
    pub fn to_source(
        &self,
        root: Vec3,
        local: &[Quat],
        keep: Option<&[Quat]>,
    ) -> (Vec3, Vec<Quat>) {
        let m = self.map_to_source(root, local, keep);
        (m.root, m.local)
    }

    /// [`Self::to_source`], with the source's global orientations.
    pub fn map_to_source(&self, root: Vec3, local: &[Quat], keep: Option<&[Quat]>) -> Mapped {
        self.map_to_source_from(root, &global_rotations(&self.target, local), keep)
    }

    /// [`Self::map_to_source`] from the target pose's global orientations.
    pub fn map_to_source_from(&self, root: Vec3, global: &[Quat], keep: Option<&[Quat]>) -> Mapped {
        map(
            (&self.target, self.target_pelvis),
            (&self.source, self.source_pelvis),
            &self.to_source,
            &self.source_ref,
            (root, global, 1.0 / self.scale),
            keep,
        )
    }
}

impl Retarget {
    /// A whole clip of the source skeleton as a clip of the target (same frames and timing;
    /// translation channels other than the root's are dropped).
    pub fn clip_to_target(&self, clip: &super::Clip) -> super::Clip {
        let n = clip.frames();
        let mut root_translation = Vec::with_capacity(n);
        let mut rotations = Vec::with_capacity(n * self.target.len());
        for f in 0..n {
            let m = self.map_to_target(clip.root_translation[f], clip.frame_rotations(f));
            root_translation.push(m.root);
            rotations.extend(m.local);
        }
        super::Clip {
            skeleton: self.target.clone(),
            frame_time: clip.frame_time,
            root_translation,
            rotations,
            translations: None,
        }
    }
}

/// Global orientations of one pose of `skel`.
fn global_rotations(skel: &Skeleton, local: &[Quat]) -> Vec<Quat> {
    let mut g = vec![Quat::IDENTITY; skel.len()];
    kinematics::global_rotations_into(skel, local, &mut g);
    g
}

/// A pose mapped onto the other skeleton: root translation, local rotations and global
/// orientations (positions along a chain from them: [`kinematics::joint_position`]).
#[derive(Clone, Debug)]
pub struct Mapped {
    pub root: Vec3,
    pub local: Vec<Quat>,
    pub global: Vec<Quat>,
}

/// One pose from skeleton `from` (its global orientations `other`) onto skeleton `to` through
/// `pairs`, the pelvis's position scaled by `scale`. Only orientations are propagated: the one
/// position needed is the pelvis's, along its (short) chain.
fn map(
    (from, from_pelvis): (&Skeleton, usize),
    (to, to_pelvis): (&Skeleton, usize),
    pairs: &[Option<(usize, Quat)>],
    reference: &[Quat],
    (root, other, scale): (Vec3, &[Quat], f32),
    keep: Option<&[Quat]>,
) -> Mapped {
    let pelvis = kinematics::joint_position(from, root, other, from_pelvis) * scale;
    let global = map_globals(to, pairs, other, reference, keep);
    Mapped {
        root: place_root(to, to_pelvis, pelvis, &global),
        local: to_local(to, &global),
        global,
    }
}

/// Global orientations of `skel` from the other skeleton's globals through the pairs; joints
/// without a partner follow their parent with `keep`'s or the reference's local rotation.
fn map_globals(
    skel: &Skeleton,
    pairs: &[Option<(usize, Quat)>],
    other: &[Quat],
    reference: &[Quat],
    keep: Option<&[Quat]>,
) -> Vec<Quat> {
    let mut g = vec![Quat::IDENTITY; skel.len()];
    for j in 0..skel.len() {
        g[j] = match (pairs[j], skel.parents[j]) {
            (Some((o, m)), _) => (other[o] * m).normalize(),
            (None, parent) => {
                let l = keep.and_then(|k| k.get(j).copied()).unwrap_or(reference[j]);
                parent.map_or(l, |p| g[p] * l)
            }
        };
    }
    g
}

/// Root translation that puts the pelvis at `pelvis_pos` given the global orientations.
fn place_root(skel: &Skeleton, pelvis: usize, pelvis_pos: Vec3, g: &[Quat]) -> Vec3 {
    let mut offset = Vec3::ZERO;
    let mut j = pelvis;
    while let Some(p) = skel.parents[j] {
        offset += g[p] * skel.offsets[j];
        j = p;
    }
    pelvis_pos - offset
}

/// Local rotations from global orientations.
fn to_local(skel: &Skeleton, g: &[Quat]) -> Vec<Quat> {
    (0..skel.len())
        .map(|j| match skel.parents[j] {
            Some(p) => (g[p].conjugate() * g[j]).normalize(),
            None => g[j],
        })
        .collect()
}

/// What a mapping covers, for `Opened`, `ResolveSkeleton` and `inspect`.
#[derive(Clone, Debug, Serialize)]
pub struct MappingReport {
    pub coverage: f32,
    pub pairs: Vec<(String, String)>,
    pub warnings: Vec<String>,
}

impl From<&Retarget> for MappingReport {
    fn from(r: &Retarget) -> Self {
        Self {
            coverage: r.coverage,
            pairs: r.pairs.clone(),
            warnings: r.warnings.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mocap::Channel;

    /// A stick figure in metres; `spine` joints between the pelvis and the chest, bones along
    /// `axis` in the rest pose when `axis` is not Y (then a standing reference is given).
    fn figure(spine: usize, names: &str) -> Skeleton {
        let mut names_v = vec![format!("{names}pelvis")];
        let mut parents = vec![None];
        let mut offsets = vec![Vec3::ZERO];
        let mut add = |name: &str, parent: usize, off: Vec3| {
            names_v.push(format!("{names}{name}"));
            parents.push(Some(parent));
            offsets.push(off);
            names_v.len() - 1
        };
        for (side, x) in [("l", 0.1), ("r", -0.1)] {
            let h = add(&format!("{side}hip"), 0, Vec3::new(x, -0.05, 0.0));
            let k = add(&format!("{side}knee"), h, Vec3::new(0.0, -0.42, 0.0));
            let a = add(&format!("{side}ankle"), k, Vec3::new(0.0, -0.42, 0.0));
            add(&format!("{side}toe"), a, Vec3::new(0.0, -0.06, 0.14));
        }
        let mut top = 0;
        for i in 0..spine {
            top = add(
                &format!("spine{i}"),
                top,
                Vec3::new(0.0, 0.5 / spine as f32, 0.0),
            );
        }
        let n = add("neck", top, Vec3::new(0.0, 0.1, 0.0));
        add("head", n, Vec3::new(0.0, 0.12, 0.0));
        for (side, x) in [("l", 1.0), ("r", -1.0)] {
            let c = add(&format!("{side}clav"), top, Vec3::new(0.03 * x, 0.05, 0.0));
            let s = add(&format!("{side}arm"), c, Vec3::new(0.15 * x, 0.0, 0.0));
            let e = add(&format!("{side}elbow"), s, Vec3::new(0.28 * x, 0.0, 0.0));
            let w = add(&format!("{side}wrist"), e, Vec3::new(0.25 * x, 0.0, 0.0));
            add(&format!("{side}fingers"), w, Vec3::new(0.08 * x, 0.0, 0.0));
        }
        let n = names_v.len();
        Skeleton {
            names: names_v,
            parents,
            offsets,
            end_sites: vec![],
            channels: vec![vec![Channel::Xrotation]; n],
            reference: None,
        }
    }

    #[test]
    fn a_pose_goes_there_and_back() {
        // Source with a four-joint spine onto a target with two, and back: the pairs recover
        // the source's globals exactly, the rest come back from `keep`.
        let (src, tgt) = (Arc::new(figure(4, "a_")), Arc::new(figure(2, "b_")));
        let r = Retarget::new(src.clone(), tgt.clone());
        assert!(r.coverage > 0.99, "{} {:?}", r.coverage, r.warnings);
        let local: Vec<Quat> = (0..src.len())
            .map(|j| Quat::from_euler(glam::EulerRot::XYZ, 0.1 * j as f32, -0.05 * j as f32, 0.2))
            .collect();
        let root = Vec3::new(0.3, 0.9, -1.0);
        let (tr, tl) = r.to_target(root, &local);
        let (sr, sl) = r.to_source(tr, &tl, Some(&local));
        assert!((sr - root).length() < 1e-4, "{sr} vs {root}");
        let (a, _) = kinematics::global_pose(&src, root, &local);
        let (b, _) = kinematics::global_pose(&src, sr, &sl);
        for (j, (x, y)) in a.iter().zip(&b).enumerate() {
            assert!(
                (*x - *y).length() < 1e-3,
                "joint {}: {x} vs {y}",
                src.names[j]
            );
        }
        // In the target, the bones point where the source's do (a T-pose maps to a T-pose).
        let (sp, _) = kinematics::global_pose(&src, root, &vec![Quat::IDENTITY; src.len()]);
        let (t0, tl0) = r.to_target(root, &vec![Quat::IDENTITY; src.len()]);
        let (tp, _) = kinematics::global_pose(&tgt, t0, &tl0);
        let dir = |p: &[Vec3], s: &Skeleton, a: &str, b: &str| {
            (p[s.index_of(b).unwrap()] - p[s.index_of(a).unwrap()]).normalize()
        };
        let d1 = dir(&sp, &src, "a_larm", "a_lelbow");
        let d2 = dir(&tp, &tgt, "b_larm", "b_lelbow");
        assert!(d1.dot(d2) > 0.999, "{d1} vs {d2}");
    }
}
