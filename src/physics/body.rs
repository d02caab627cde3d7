//! The body model: segment masses, centres of mass and inertia for a skeleton.
//!
//! Segment parameters are the adult male values of de Leva (1996), "Adjustments to
//! Zatsiorsky–Seluyanov's segment inertia parameters", J. Biomechanics 29(9): mass as a share of
//! body mass, centre of mass as a share of segment length, radii of gyration as shares of
//! segment length. The subject defaults to the paper's: 70 kg, 1.78 m.
//!
//! Joints map to segments by their role ([`crate::mocap::names`]); when a segment spans several
//! joints (LAFAN1's Spine1 + Spine2, ASF's wrist + hand) its mass is shared by bone length.
//! Joints that carry no captured data (fingers, eyes) get no mass. If the names map less than
//! 80 % of the body mass (an unknown naming scheme), the fallback shares the whole mass among
//! all bones in proportion to their length, with thin-rod inertia.

use glam::{Mat3, Quat, Vec3};

use crate::mocap::Skeleton;
use crate::mocap::kinematics;
use crate::mocap::lanes::{LANES, Vec3Lanes};
use crate::mocap::names::{self, Role, Side};

/// Default subject mass (kg), the paper's subject.
pub const DEFAULT_MASS: f32 = 70.0;
/// Default subject height (m), the paper's subject.
pub const DEFAULT_HEIGHT: f32 = 1.78;

/// One de Leva segment: mass share, COM share of length measured from the end where our joint
/// sits, and radii of gyration (across the bone — mean of sagittal and transverse — and along).
#[derive(Clone, Copy, Debug)]
struct Table {
    mass: f32,
    com: f32,
    r_across: f32,
    r_along: f32,
}

/// de Leva 1996, male. Trunk and head COM shares are converted so they count from the lower end,
/// where the skeleton's joint is (de Leva measures them from the upper end).
fn table(role: Role) -> Option<Table> {
    let t = |mass: f32, com: f32, sag: f32, trans: f32, long: f32| Table {
        mass: mass / 100.0,
        com: com / 100.0,
        r_across: (sag + trans) / 200.0,
        r_along: long / 100.0,
    };
    Some(match role {
        // Lower trunk (pelvis), with the short pelvis-to-hip bones: 11.17 %, COM 61.15 % from OMPH.
        Role::Pelvis | Role::HipJoint => t(11.17, 100.0 - 61.15, 61.5, 55.1, 58.7),
        // Middle trunk: 16.33 %, COM 45.02 % from XYPH.
        Role::LowerSpine => t(16.33, 100.0 - 45.02, 48.2, 38.3, 46.8),
        // Upper trunk (with the clavicles): 15.96 %, COM 50.66 % from CERV.
        Role::UpperSpine | Role::Clavicle => t(15.96, 100.0 - 50.66, 50.5, 32.0, 46.5),
        // Head and neck: 6.94 %, COM 59.76 % from the vertex.
        Role::Neck | Role::Head => t(6.94, 100.0 - 59.76, 36.2, 37.6, 31.2),
        Role::UpperArm => t(2.71, 57.72, 28.5, 26.9, 15.8),
        Role::Forearm => t(1.62, 45.74, 27.6, 26.5, 12.1),
        Role::Hand => t(0.61, 79.00, 62.8, 51.3, 40.1),
        Role::Thigh => t(14.16, 40.95, 32.9, 32.9, 14.9),
        Role::Shin => t(4.33, 44.59, 25.5, 24.9, 10.3),
        Role::Foot | Role::Toe => t(1.37, 44.15, 25.7, 24.5, 12.4),
        Role::Finger | Role::Eye | Role::Extra | Role::Unknown => return None,
    })
}

/// The segment a joint drives: a rigid stick from the joint to `bone` (in the joint's frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// kg (0 for joints without a segment).
    pub mass: f32,
    /// The bone from the joint to its distal end, in the joint's local frame (m).
    pub bone: Vec3,
    /// Centre of mass as a share of the bone from the joint.
    pub com: f32,
    /// Radius of gyration about the COM, across the bone, as a share of its length.
    pub r_across: f32,
    /// Radius of gyration about the bone's own axis, as a share of its length.
    pub r_along: f32,
}

impl Segment {
    /// Length of the bone (m).
    pub fn length(&self) -> f32 {
        self.bone.length()
    }

    /// Centre of mass in the world, given the joint's global position and orientation.
    pub fn com_world(&self, pos: Vec3, rot: Quat) -> Vec3 {
        pos + rot * (self.bone * self.com)
    }

    /// Inertia tensor in the joint's local frame about a point `along` × bone from the joint
    /// (`along = com` gives the tensor about the COM, 0 about the joint), kg·m².
    pub fn inertia_local(&self, along: f32) -> Mat3 {
        let l = self.length();
        if self.mass <= 0.0 || l <= 0.0 {
            return Mat3::ZERO;
        }
        let u = self.bone / l;
        let i_across = self.mass * (self.r_across * l).powi(2);
        let i_along = self.mass * (self.r_along * l).powi(2);
        // I = i_across (1 - u uᵀ) + i_along u uᵀ, then the parallel-axis shift along the bone.
        let uut = Mat3::from_cols(u * u.x, u * u.y, u * u.z);
        let d = (self.com - along) * l;
        let shift = self.mass * d * d;
        (Mat3::IDENTITY - uut) * (i_across + shift) + uut * i_along
    }
}

/// Segment masses and geometry for every joint of a skeleton.
#[derive(Clone, Debug)]
pub struct BodyModel {
    /// kg.
    pub total_mass: f32,
    /// m.
    pub height: f32,
    /// One per joint; joints without a segment have zero mass.
    pub segments: Vec<Segment>,
    /// True when the fallback (mass by bone length) was used.
    pub fallback: bool,
}

impl BodyModel {
    /// Builds the model for a skeleton (in metres) and a subject of `mass` kg and `height` m.
    pub fn new(skel: &Skeleton, mass: f32, height: f32) -> Self {
        let roles = names::roles(skel);
        let bones = distal_bones(skel, &roles);
        let lengths: Vec<f32> = bones.iter().map(|b| b.length()).collect();
        // Which table group does each joint belong to, and how long is each group in total?
        // Trunk and head groups are one per body; limb groups one per side.
        let group = |j: usize| {
            let (role, side) = roles[j];
            let trunk = matches!(
                role,
                Role::Pelvis
                    | Role::HipJoint
                    | Role::LowerSpine
                    | Role::UpperSpine
                    | Role::Clavicle
                    | Role::Neck
                    | Role::Head
            );
            table(role).map(|t| (t.mass.to_bits(), if trunk { Side::Center } else { side }))
        };
        let mut segments = vec![
            Segment {
                mass: 0.0,
                bone: Vec3::ZERO,
                com: 0.5,
                r_across: 0.0,
                r_along: 0.0
            };
            skel.len()
        ];
        let mut mapped = 0.0;
        let mut seen = std::collections::HashSet::new();
        for j in 0..skel.len() {
            segments[j].bone = bones[j];
            let (Some(t), Some(g)) = (table(roles[j].0), group(j)) else {
                continue;
            };
            let group_len: f32 = (0..skel.len())
                .filter(|&k| group(k) == Some(g))
                .map(|k| lengths[k])
                .sum();
            if group_len <= 0.0 {
                continue;
            }
            if seen.insert(g) {
                // Sided groups (limbs) count per side; centre groups once.
                mapped += t.mass;
            }
            segments[j] = Segment {
                mass: mass * t.mass * lengths[j] / group_len,
                bone: bones[j],
                com: t.com,
                r_across: t.r_across,
                r_along: t.r_along,
            };
        }
        let fallback = mapped < 0.8 || !mapped.is_finite();
        if fallback {
            let total: f32 = lengths.iter().sum();
            for j in 0..skel.len() {
                let share = if total > 0.0 {
                    lengths[j] / total
                } else {
                    1.0 / skel.len() as f32
                };
                // Thin rod: I about the centre = m l²/12, so the radius is l/√12; along ≈ 0.
                segments[j] = Segment {
                    mass: mass * share,
                    bone: bones[j],
                    com: 0.5,
                    r_across: (1.0f32 / 12.0).sqrt(),
                    r_along: 0.05,
                };
            }
        } else {
            // Renormalise so the masses add up to the subject's mass exactly.
            let sum: f32 = segments.iter().map(|s| s.mass).sum();
            segments.iter_mut().for_each(|s| s.mass *= mass / sum);
        }
        BodyModel {
            total_mass: mass,
            height,
            segments,
            fallback,
        }
    }

    /// With the default subject (70 kg, 1.78 m).
    pub fn default_for(skel: &Skeleton) -> Self {
        Self::new(skel, DEFAULT_MASS, DEFAULT_HEIGHT)
    }

    /// Whole-body centre of mass of one frame's global pose.
    pub fn com(&self, pos: &[Vec3], rot: &[Quat]) -> Vec3 {
        let mut acc = Vec3::ZERO;
        let mut m = 0.0;
        for (j, s) in self.segments.iter().enumerate() {
            if s.mass > 0.0 {
                acc += s.com_world(pos[j], rot[j]) * s.mass;
                m += s.mass;
            }
        }
        if m > 0.0 { acc / m } else { pos[0] }
    }

    /// [`Self::com`] of several frames, posed in lanes ([`kinematics::poses_visit`]) and summed
    /// there, with no pose copied out: one COM per frame of `frames`, the same values.
    /// `posed` is [`Self::kinematic_joints`] (or a list that holds it).
    pub fn coms(
        &self,
        skel: &Skeleton,
        frames: &[kinematics::FrameRef],
        posed: &[usize],
    ) -> Vec<Vec3> {
        debug_assert!(
            self.massive_joints()
                .all(|j| posed.binary_search(&j).is_ok())
        );
        let mut out = Vec::with_capacity(frames.len());
        let Some(&last) = posed.last() else {
            return out;
        };
        // The mass summed in [`Self::com`]'s order.
        let mut m = 0.0;
        for s in self.segments.iter().filter(|s| s.mass > 0.0) {
            m += s.mass;
        }
        let (mut acc, mut root) = (Vec3Lanes::<LANES>::ZERO, Vec3Lanes::<LANES>::ZERO);
        kinematics::poses_visit(skel, frames, posed.iter().copied(), |_, used, j, p, r| {
            if j == 0 {
                root = *p;
            }
            let s = &self.segments[j];
            if s.mass > 0.0 {
                let c = r.rotate(&Vec3Lanes::splat(s.bone * s.com));
                for i in 0..LANES {
                    acc.x[i] += (p.x[i] + c.x[i]) * s.mass;
                    acc.y[i] += (p.y[i] + c.y[i]) * s.mass;
                    acc.z[i] += (p.z[i] + c.z[i]) * s.mass;
                }
            }
            if j == last {
                out.extend((0..used).map(|k| if m > 0.0 { acc.get(k) / m } else { root.get(k) }));
                acc = Vec3Lanes::<LANES>::ZERO;
            }
        });
        out
    }

    /// The joints whose global pose [`Self::com`] and the momenta read, with their ancestors
    /// (the root included): the list [`kinematics::joint_poses_into`] poses. A hand's fingers
    /// and the eyes carry no mass, so on a skeleton that has them this is about half of it.
    pub fn kinematic_joints(&self, skel: &Skeleton, also: &[usize]) -> Vec<usize> {
        let massive = self.massive_joints();
        kinematics::with_ancestors(skel, massive.chain([0]).chain(also.iter().copied()))
    }

    /// Joints that carry mass.
    pub fn massive_joints(&self) -> impl Iterator<Item = usize> + '_ {
        self.segments
            .iter()
            .enumerate()
            .filter(|(_, s)| s.mass > 0.0)
            .map(|(j, _)| j)
    }
}

/// For every joint, the bone it drives, in its own frame: towards its main child (a centre
/// child first — the spine for the pelvis, the neck for the chest — else the longest child),
/// or its End Site for a leaf.
fn distal_bones(skel: &Skeleton, roles: &[(Role, Side)]) -> Vec<Vec3> {
    let children = skel.children();
    (0..skel.len())
        .map(|j| {
            let real: Vec<usize> = children[j]
                .iter()
                .copied()
                .filter(|&c| !matches!(roles[c].0, Role::Finger | Role::Eye | Role::Extra))
                .collect();
            let pick = |cands: &[usize]| {
                cands.iter().copied().max_by(|&a, &b| {
                    skel.offsets[a]
                        .length()
                        .total_cmp(&skel.offsets[b].length())
                })
            };
            let centre: Vec<usize> = real
                .iter()
                .copied()
                .filter(|&c| roles[c].1 == Side::Center)
                .collect();
            let side_match: Vec<usize> = real
                .iter()
                .copied()
                .filter(|&c| roles[c].1 == roles[j].1)
                .collect();
            let chosen = if roles[j].1 == Side::Center {
                pick(&centre).or_else(|| pick(&real))
            } else {
                pick(&side_match).or_else(|| pick(&real))
            };
            if let Some(c) = chosen {
                return skel.offsets[c];
            }
            if let Some((_, o)) = skel.end_sites.iter().find(|(p, _)| *p == j) {
                return *o;
            }
            massless_children_bone(skel, roles, &children[j], j)
        })
        .collect()
}

/// The bone of a joint whose only children carry no data (fingers, eyes) and that has no End
/// Site — CMU Daz-style `rHand` (five finger roots) and `head` (two eyes). Without a bone the
/// segment would get no mass (the hands' 1.2 % and the head's share of 6.94 % lost, the head's
/// mass moved down to the neck). A hand's bone runs to the mean of its finger roots (de Leva's
/// hand COM is measured towards the third metacarpale, the middle finger's root); a head's
/// bone continues its neck's direction for [`HEAD_LENGTH_SHARE`] of a 1.78 m body, less the
/// neck bone (de Leva's head segment runs from the 7th cervical vertebra to the vertex).
fn massless_children_bone(
    skel: &Skeleton,
    roles: &[(Role, Side)],
    children: &[usize],
    j: usize,
) -> Vec3 {
    if children.is_empty() {
        return Vec3::ZERO;
    }
    match roles[j].0 {
        Role::Hand => {
            children.iter().map(|&c| skel.offsets[c]).sum::<Vec3>() / children.len() as f32
        }
        Role::Head => {
            let up = skel.offsets[j].normalize_or(Vec3::Y);
            let neck = skel.offsets[j].length();
            // Scale from the skeleton itself: the neck-to-head bone is ~1/4 of the C7-vertex span.
            let span = (HEAD_LENGTH_SHARE * DEFAULT_HEIGHT)
                .max(4.0 * neck)
                .min(8.0 * neck.max(1e-3));
            up * (span - neck).max(0.5 * span)
        }
        _ => Vec3::ZERO,
    }
}

/// de Leva (1996), male: the head-and-neck segment (cervicale to vertex) is 24.29 cm of a
/// 174.1 cm stature.
const HEAD_LENGTH_SHARE: f32 = 24.29 / 174.1;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mocap::bvh;

    fn cmu() -> Skeleton {
        let mut c = bvh::read_file(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../shared/mocap/cmu/walk/07_01.bvh"
        ))
        .unwrap();
        c.scale(0.01);
        (*c.skeleton).clone()
    }

    #[test]
    fn coms_in_lanes_are_each_frames_com() {
        let mut c = bvh::read_file(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../shared/mocap/cmu/walk/07_01.bvh"
        ))
        .unwrap();
        c.scale(0.01);
        let b = BodyModel::default_for(&c.skeleton);
        let posed = b.kinematic_joints(&c.skeleton, &[]);
        let n = c.joints();
        // One frame, a part chunk and several full ones.
        for count in [1, 5, 21] {
            let refs: Vec<_> = (0..count)
                .map(|k| kinematics::FrameRef::of(&c, 3 * k))
                .collect();
            let got = b.coms(&c.skeleton, &refs, &posed);
            assert_eq!(got.len(), count);
            for (k, g) in got.iter().enumerate() {
                let (p, r) = kinematics::frame_pose(&c, 3 * k);
                let want = b.com(&p, &r);
                if cfg!(all(target_arch = "x86_64", not(target_feature = "fma"))) {
                    assert_eq!(*g, want, "frame {k} of {count}");
                } else {
                    assert!(g.abs_diff_eq(want, 1e-5), "{g} vs {want}");
                }
            }
        }
        assert!(posed.len() < n, "the fingers are not posed");
    }

    #[test]
    fn masses_add_up_and_skip_fingers() {
        let s = cmu();
        let b = BodyModel::default_for(&s);
        assert!(!b.fallback);
        let sum: f32 = b.segments.iter().map(|x| x.mass).sum();
        assert!((sum - 70.0).abs() < 1e-3, "{sum}");
        let finger = s.index_of("rIndex1").unwrap();
        assert_eq!(b.segments[finger].mass, 0.0);
        let thigh = s.index_of("lThigh").unwrap();
        assert!(
            (b.segments[thigh].mass - 0.1416 * 70.0).abs() < 0.3,
            "{}",
            b.segments[thigh].mass
        );
    }

    #[test]
    fn head_and_hands_without_end_sites_get_mass() {
        let s = cmu();
        let b = BodyModel::default_for(&s);
        for name in ["head", "rHand", "lHand"] {
            let j = s.index_of(name).unwrap();
            assert!(b.segments[j].mass > 0.1, "{name}: {:?}", b.segments[j]);
        }
        // The head's COM sits above the head joint, not at the neck.
        let head = b.segments[s.index_of("head").unwrap()];
        assert!(head.bone.y > 0.05 && head.bone.length() < 0.3, "{head:?}");
        let hand = b.segments[s.index_of("rHand").unwrap()];
        assert!((0.03..0.15).contains(&hand.length()), "{hand:?}");
    }

    #[test]
    fn meaningless_names_map_from_the_structure() {
        // Roles come from the skeleton's shape: j0…jN get the same segments as the names.
        let named = BodyModel::default_for(&cmu());
        let mut s = cmu();
        for (i, n) in s.names.iter_mut().enumerate() {
            *n = format!("j{i}");
        }
        let b = BodyModel::default_for(&s);
        assert!(!b.fallback);
        for (x, y) in b.segments.iter().zip(&named.segments) {
            assert!((x.mass - y.mass).abs() < 1e-4, "{x:?} vs {y:?}");
        }
        let sum: f32 = b.segments.iter().map(|x| x.mass).sum();
        assert!((sum - 70.0).abs() < 1e-2);
    }

    #[test]
    fn rod_inertia_about_the_end_is_a_third() {
        let s = Segment {
            mass: 3.0,
            bone: Vec3::X * 2.0,
            com: 0.5,
            r_across: (1.0f32 / 12.0).sqrt(),
            r_along: 0.0,
        };
        let i = s.inertia_local(0.0);
        assert!((i.y_axis.y - 3.0 * 4.0 / 3.0).abs() < 1e-4, "{i:?}");
        assert!(i.x_axis.x.abs() < 1e-6);
    }
}
