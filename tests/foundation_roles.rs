//! Joint roles from the skeleton's structure on every shared family: a golden table per
//! family, no joint left unknown, and the same mapping with the names replaced by j0…jN.

#[path = "foundation_common.rs"]
mod common;

use recoil::mocap::names::Role;
use recoil::mocap::roles;

/// One representative file per family and its golden mapping (joint role/side, in file order).
const GOLDEN: [(&str, &str); 4] = [
    (
        "cmu/walk/07_01.bvh",
        "hip Pelvis/Center, abdomen LowerSpine/Center, chest UpperSpine/Center, neck Neck/Center, \
         head Head/Center, leftEye Eye/Left, rightEye Eye/Right, rCollar Clavicle/Right, \
         rShldr UpperArm/Right, rForeArm Forearm/Right, rHand Hand/Right, rThumb1 Finger/Right, \
         rThumb2 Finger/Right, rIndex1 Finger/Right, rIndex2 Finger/Right, rMid1 Finger/Right, \
         rMid2 Finger/Right, rRing1 Finger/Right, rRing2 Finger/Right, rPinky1 Finger/Right, \
         rPinky2 Finger/Right, lCollar Clavicle/Left, lShldr UpperArm/Left, lForeArm Forearm/Left, \
         lHand Hand/Left, lThumb1 Finger/Left, lThumb2 Finger/Left, lIndex1 Finger/Left, \
         lIndex2 Finger/Left, lMid1 Finger/Left, lMid2 Finger/Left, lRing1 Finger/Left, \
         lRing2 Finger/Left, lPinky1 Finger/Left, lPinky2 Finger/Left, rButtock HipJoint/Right, \
         rThigh Thigh/Right, rShin Shin/Right, rFoot Foot/Right, lButtock HipJoint/Left, \
         lThigh Thigh/Left, lShin Shin/Left, lFoot Foot/Left",
    ),
    (
        "lafan1/segments/walk2_subject1_walk.bvh",
        "Hips Pelvis/Center, LeftUpLeg Thigh/Left, LeftLeg Shin/Left, LeftFoot Foot/Left, \
         LeftToe Toe/Left, RightUpLeg Thigh/Right, RightLeg Shin/Right, RightFoot Foot/Right, \
         RightToe Toe/Right, Spine LowerSpine/Center, Spine1 UpperSpine/Center, \
         Spine2 UpperSpine/Center, Neck Neck/Center, Head Head/Center, \
         LeftShoulder Clavicle/Left, LeftArm UpperArm/Left, LeftForeArm Forearm/Left, \
         LeftHand Hand/Left, RightShoulder Clavicle/Right, RightArm UpperArm/Right, \
         RightForeArm Forearm/Right, RightHand Hand/Right",
    ),
    (
        "animdrawings/walk/walk.bvh",
        "Hips Pelvis/Center, Spine LowerSpine/Center, Spine1 UpperSpine/Center, \
         Spine2 UpperSpine/Center, Spine3 UpperSpine/Center, Neck Neck/Center, Head Head/Center, \
         RightShoulder Clavicle/Right, RightArm UpperArm/Right, RightForeArm Forearm/Right, \
         RightHand Hand/Right, RightHandEnd Finger/Right, RightHandThumb1 Finger/Right, \
         LeftShoulder Clavicle/Left, LeftArm UpperArm/Left, LeftForeArm Forearm/Left, \
         LeftHand Hand/Left, LeftHandEnd Finger/Left, LeftHandThumb1 Finger/Left, \
         RightUpLeg Thigh/Right, RightLeg Shin/Right, RightFoot Foot/Right, \
         RightToeBase Toe/Right, LeftUpLeg Thigh/Left, LeftLeg Shin/Left, LeftFoot Foot/Left, \
         LeftToeBase Toe/Left",
    ),
    (
        "cmu-biovision/walk/131_01.bvh",
        "Hips Pelvis/Center, LHipJoint HipJoint/Left, LeftHip Thigh/Left, LeftKnee Shin/Left, \
         LeftAnkle Foot/Left, LeftToe Toe/Left, RHipJoint HipJoint/Right, RightHip Thigh/Right, \
         RightKnee Shin/Right, RightAnkle Foot/Right, RightToe Toe/Right, \
         lowerback LowerSpine/Center, Chest UpperSpine/Center, Chest2 UpperSpine/Center, \
         lowerneck Neck/Center, Neck Neck/Center, Head Head/Center, LeftCollar Clavicle/Left, \
         LeftShoulder UpperArm/Left, LeftElbow Forearm/Left, LeftWrist Hand/Left, \
         lhand Finger/Left, LFingers Finger/Left, LThumb Finger/Left, \
         RightCollar Clavicle/Right, RightShoulder UpperArm/Right, RightElbow Forearm/Right, \
         RightWrist Hand/Right, rhand Finger/Right, RFingers Finger/Right, RThumb Finger/Right",
    ),
];

fn table(skel: &recoil::mocap::Skeleton) -> String {
    let m = roles::solve(skel);
    skel.names
        .iter()
        .zip(&m.roles)
        .map(|(n, (r, s))| format!("{n} {r:?}/{s:?}"))
        .collect::<Vec<_>>()
        .join(", ")
}

#[test]
fn golden_role_tables_per_family() {
    let m = common::manifest();
    for (rel, want) in GOLDEN {
        let c = common::load(&m, rel);
        let want = want.split_whitespace().collect::<Vec<_>>().join(" ");
        assert_eq!(table(&c.skeleton), want, "{rel}");
    }
}

#[test]
fn every_joint_of_every_shared_skeleton_gets_a_role_and_names_do_not_matter() {
    let m = common::manifest();
    let mut seen = std::collections::BTreeSet::new();
    for e in m.clips.iter().filter(|e| m.resolve(e).is_file()) {
        let c = common::load(&m, &e.path.to_string_lossy());
        if !seen.insert(c.skeleton.topology_id()) {
            continue;
        }
        let map = roles::solve(&c.skeleton);
        let name = e.path.display();
        assert!(map.from_structure, "{name}: {:?}", map.warnings);
        assert!(!map.roles.iter().any(|r| r.0 == Role::Unknown), "{name}");
        assert_eq!(map.core_coverage(), 1.0, "{name}: {}", table(&c.skeleton));
        // Meaningless names: the same roles from the shape alone.
        let mut anon = (*c.skeleton).clone();
        for (i, n) in anon.names.iter_mut().enumerate() {
            *n = format!("j{i}");
        }
        let a = roles::solve(&anon);
        for (j, (x, y)) in map.roles.iter().zip(&a.roles).enumerate() {
            // Eyes are told from other head helpers only by name.
            let same = x == y || (x.0 == Role::Eye && y.0 == Role::Extra);
            assert!(
                same,
                "{name}: joint {} {x:?} vs {y:?} unnamed",
                c.skeleton.names[j]
            );
        }
        eprintln!(
            "{name:45} {} joints, confidence {:.2}, warnings {:?}",
            c.joints(),
            map.overall_confidence(),
            map.warnings
        );
    }
    assert!(seen.len() >= 5, "{} skeleton kinds", seen.len());
}

/// The roles do not depend on the pose the skeleton is solved in. A capture whose rest pose
/// shows no body is solved in one of its own frames (`roles::ensure_reference`), and a client
/// may send any standing pose as its reference; so every walk and run of every family (the
/// held-out ones too) is solved again in a frame every 0.5 s, and must give its own roles. Before
/// the limbs were measured along their bones and paired left and right, 128 of these 773 frames
/// gave other roles: a running frame's raised knee brought the foot near the hip and shifted
/// that leg's roles down by one in 3 (its toe taken for its foot, the leg 15 % short), and an
/// arm swung across the body took the other arm's side in most of the rest. 7 are left: a hand
/// raised above the head taken for the head, and a walk whose feet point backwards.
#[test]
fn roles_are_the_same_whichever_frame_is_the_reference_pose() {
    let m = common::manifest();
    let (mut frames, mut other, mut legs) = (0, 0, 0);
    let leg_role = |r: Role| {
        matches!(
            r,
            Role::HipJoint | Role::Thigh | Role::Shin | Role::Foot | Role::Toe
        )
    };
    for e in &m.clips {
        let rel = e.path.to_string_lossy().into_owned();
        if !matches!(
            e.motion,
            Some(recoil::labels::MotionType::Walk | recoil::labels::MotionType::Run)
        ) {
            continue;
        }
        let clip = common::load(&m, &rel);
        let own = roles::solve(&clip.skeleton);
        let step = (0.5 / clip.frame_time).round().max(1.0) as usize;
        for f in (0..clip.frames()).step_by(step) {
            let mut s = (*clip.skeleton).clone();
            s.reference = Some(clip.frame_rotations(f).to_vec());
            let got = roles::solve(&s);
            frames += 1;
            other += usize::from(got.roles != own.roles);
            // A leg's joints keep their place in the leg (whatever side they are given).
            let shifted = (0..s.len()).any(|j| {
                (leg_role(own.roles[j].0) || leg_role(got.roles[j].0))
                    && got.roles[j].0 != own.roles[j].0
            });
            legs += usize::from(shifted);
            if !shifted {
                let (a, b) = (roles::leg_length(&s), roles::leg_length(&clip.skeleton));
                assert!(
                    a.zip(b).is_some_and(|(a, b)| (a - b).abs() < 1e-3),
                    "{rel} frame {f}: leg {a:?} against {b:?}"
                );
            }
        }
    }
    eprintln!("{other} of {frames} reference frames give other roles; {legs} of them shift a leg");
    assert!(frames > 500, "{frames} frames");
    assert_eq!(
        legs, 0,
        "{legs} of {frames} reference frames shift a leg's roles"
    );
    assert!(
        other * 50 <= frames,
        "{other} of {frames} reference frames give other roles"
    );
}
