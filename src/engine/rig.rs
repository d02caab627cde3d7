//! What the engine reads off a skeleton on every push, solved once per skeleton: the heading
//! rule, the leg length (the body-size measure of blending), the joints of the pose features,
//! the joint of every exertion point and what the online motion type reads.
//!
//! All of them come from the joint roles ([`crate::mocap::names::roles`]), whose solver walks
//! the hierarchy and matches names: a few tens of microseconds a call, which a push used to pay
//! a dozen times over. A session keeps the rig of its skeleton, the index one per clip.

use crate::analysis::window::WindowBody;
use crate::labels::Exertion;
use crate::mocap::kinematics::HeadingRule;
use crate::mocap::names::{Role, Side};
use crate::mocap::{Skeleton, footlock, roles};
use crate::physics::body::BodyModel;

/// The role-derived facts of one skeleton (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct Rig {
    /// [`HeadingRule::for_skeleton`].
    pub heading: HeadingRule,
    /// [`super::blend::leg_length`] (m).
    pub leg_length: f32,
    /// Total mass (kg) of its default body ([`BodyModel::default_for`]): the body its clips'
    /// pushes were measured on.
    pub mass: f32,
    /// Head, hands and feet, left before right (joint order within one role and side): the
    /// joints of [`super::features::pose_features`]. The order is by role, not by joint index,
    /// so the features of two skeleton kinds line up (pooled retrieval compares them).
    pub feature_joints: Vec<usize>,
    /// The joints the pose features and the heading read, with their ancestors (the list
    /// [`crate::mocap::kinematics::joint_poses_into`] poses for them).
    pub feature_posed: Vec<usize>,
    /// The left and right foot's positions in `feature_joints`, when the roles solve both
    /// (what [`super::features::balance_features`] reads).
    pub feature_feet: Option<[usize; 2]>,
    /// [`Exertion::joint`] of every exertion point, in [`Exertion::ALL`] order.
    exertion_joints: Vec<Option<usize>>,
    /// What the online motion type reads ([`crate::analysis::window::WindowBody`]).
    pub window: WindowBody,
    /// Thigh, shin and foot of each leg ([`footlock::legs`]), and the feet and toes with their
    /// ancestors (what [`footlock::plant`] poses), when the roles solve both legs.
    pub legs: Option<([[usize; 3]; 2], Vec<usize>)>,
    /// The toe joint below each foot ([`footlock::toes`]), when the legs have them: what a
    /// planted foot pivots on once its heel lifts.
    pub toes: Option<[usize; 2]>,
    /// Per joint: whether it is a thigh or below one (what [`super::blend::Gain::legs`]
    /// marks); all false when the roles solve no leg.
    pub leg_joints: Vec<bool>,
}

impl Rig {
    /// Solves the rig of a skeleton.
    pub fn of(skel: &Skeleton) -> Self {
        let map = roles::solve(skel);
        let roles = &map.roles;
        let heading = HeadingRule::for_skeleton(skel);
        let feature_joints = feature_joints(roles);
        let foot = |side| {
            feature_joints
                .iter()
                .position(|&j| roles[j] == (Role::Foot, side))
        };
        let feature_feet = foot(Side::Left).zip(foot(Side::Right)).map(|(l, r)| [l, r]);
        let feature_posed = crate::mocap::kinematics::with_ancestors(
            skel,
            feature_joints
                .iter()
                .copied()
                .chain(heading.joints())
                .chain([0]),
        );
        let legs = footlock::legs(&map);
        let toes = legs.and_then(|legs| footlock::toes(skel, &map, legs));
        let mut leg_joints = vec![false; skel.len()];
        for thigh in legs.iter().flatten().map(|chain| chain[0]) {
            leg_joints[thigh] = true;
        }
        // Parents come before their children in a BVH hierarchy.
        for j in 0..skel.len() {
            if let Some(p) = skel.parents[j] {
                leg_joints[j] |= leg_joints[p];
            }
        }
        Self {
            heading,
            leg_length: super::blend::leg_length(skel),
            mass: BodyModel::default_for(skel).total_mass,
            feature_joints,
            feature_posed,
            feature_feet,
            exertion_joints: Exertion::ALL.iter().map(|e| e.joint(skel)).collect(),
            window: WindowBody::of(skel),
            legs: legs.map(|legs| {
                let posed = crate::mocap::kinematics::with_ancestors(
                    skel,
                    [legs[0][2], legs[1][2]]
                        .into_iter()
                        .chain(toes.into_iter().flatten()),
                );
                (legs, posed)
            }),
            toes,
            leg_joints,
        }
    }

    /// The skeleton joint of an exertion point ([`Exertion::joint`]).
    pub fn joint(&self, e: Exertion) -> Option<usize> {
        self.exertion_joints[e.index()]
    }
}

/// The joints of the pose features, in the canonical order of [`Rig::feature_joints`].
fn feature_joints(roles: &[(Role, Side)]) -> Vec<usize> {
    let rank = |(role, side): (Role, Side)| {
        let r = match role {
            Role::Head => 0,
            Role::Hand => 1,
            Role::Foot => 2,
            _ => return None,
        };
        let s = match side {
            Side::Left => 0,
            Side::Right => 1,
            Side::Center => 2,
        };
        Some(r * 3 + s)
    };
    let mut joints: Vec<(u32, usize)> = (0..roles.len())
        .filter_map(|j| Some((rank(roles[j])?, j)))
        .collect();
    joints.sort();
    joints.into_iter().map(|(_, j)| j).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rig_says_what_the_role_solver_says() {
        let dir = crate::mocap::data_dir().expect("shared mocap (set RECOIL_MOCAP_DIR)");
        let mut clip =
            crate::mocap::bvh::read_file(dir.join("lafan1/segments/walk1_subject1_walk2.bvh"))
                .unwrap();
        clip.apply(&crate::mocap::LoadOptions::default());
        let skel = &clip.skeleton;
        let rig = Rig::of(skel);
        assert_eq!(rig.heading, HeadingRule::for_skeleton(skel));
        assert!(matches!(rig.heading, HeadingRule::LeftRight { .. }));
        assert_eq!(rig.leg_length, super::super::blend::leg_length(skel));
        for &e in Exertion::ALL {
            assert_eq!(rig.joint(e), e.joint(skel), "{e}");
            assert!(rig.joint(e).is_some(), "{e}");
        }
        // A head, then the hands and the feet, left before right.
        let roles = crate::mocap::names::roles(skel);
        let order: Vec<(Role, Side)> = rig.feature_joints.iter().map(|&j| roles[j]).collect();
        assert_eq!(
            order,
            [
                (Role::Head, Side::Center),
                (Role::Hand, Side::Left),
                (Role::Hand, Side::Right),
                (Role::Foot, Side::Left),
                (Role::Foot, Side::Right),
            ]
        );
        assert_eq!(rig.feature_feet, Some([3, 4]));
        // The legs' joints: thighs and what hangs below them, nothing of the trunk or arms.
        let marked: Vec<(Role, Side)> = (0..skel.len())
            .filter(|&j| rig.leg_joints[j])
            .map(|j| roles[j])
            .collect();
        assert_eq!(marked.len(), 8, "{marked:?}");
        for role in [Role::Thigh, Role::Shin, Role::Foot, Role::Toe] {
            for side in [Side::Left, Side::Right] {
                assert!(marked.contains(&(role, side)), "{role:?} {side:?}");
            }
        }
        // The online motion type's features with the rig's skeleton facts are the ones its
        // own per-skeleton solve gives.
        use crate::analysis::window::{window_features_in, window_features_with};
        let frames = 30..clip.frames().min(150);
        let (with_rig, own) = (
            window_features_with(&rig.window, &clip, frames.clone()),
            window_features_in(&clip, frames),
        );
        assert!(
            with_rig.speed > 0.0 && with_rig.speed.is_finite(),
            "{with_rig:?}"
        );
        assert_eq!(format!("{with_rig:?}"), format!("{own:?}"));
    }
}
