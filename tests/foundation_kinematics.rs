//! Forward kinematics on the real files: rigid bones, feet on the ground.
#![allow(clippy::needless_range_loop)]

#[path = "foundation_common.rs"]
mod common;

use recoil::mocap::kinematics::forward_kinematics;
use recoil::mocap::names::{self, Role};

#[test]
fn bone_lengths_are_constant_over_every_frame() {
    let m = common::manifest();
    for e in &m.clips {
        let c = common::load(&m, &e.path.to_string_lossy());
        let p = forward_kinematics(&c);
        let lengths = c.skeleton.bone_lengths();
        let mut worst = 0.0f32;
        for f in 0..p.frames() {
            for j in 1..c.joints() {
                let parent = c.skeleton.parents[j].unwrap();
                let l = (p.position(f, j) - p.position(f, parent)).length();
                if lengths[j] > 1e-4 {
                    worst = worst.max((l - lengths[j]).abs() / lengths[j]);
                }
            }
        }
        assert!(
            worst < 1e-4,
            "{}: relative bone length error {worst}",
            e.path.display()
        );
    }
}

#[test]
fn feet_touch_the_ground_in_walking_clips() {
    // The lowest point of the feet (foot and toe joints and their End Sites) at its lowest over
    // the clip, in metres after the manifest's unit conversion: the floor is y = 0.
    let m = common::manifest();
    for e in m
        .clips
        .iter()
        .filter(|e| e.motion == Some(recoil::labels::MotionType::Walk))
    {
        let c = common::load(&m, &e.path.to_string_lossy());
        let p = forward_kinematics(&c);
        let roles = names::roles(&c.skeleton);
        let feet: Vec<usize> = (0..c.joints())
            .filter(|&j| matches!(roles[j].0, Role::Foot | Role::Toe))
            .collect();
        let mut lowest = f32::MAX;
        for f in 0..p.frames() {
            for &j in &feet {
                lowest = lowest.min(p.position(f, j).y);
                for (_, o) in c.skeleton.end_sites.iter().filter(|(k, _)| *k == j) {
                    lowest = lowest.min((p.position(f, j) + p.orientation(f, j) * *o).y);
                }
            }
        }
        eprintln!("{:45} lowest foot point {:+.3} m", e.path.display(), lowest);
        if e.path.ends_with("07_12.bvh") {
            continue; // its root trajectory is offset 0.9 m down (see the manifest)
        }
        // CMU 131_02 (Biovision naming) stands on a floor 6 cm below its zero.
        let tolerance = if e.path.starts_with("cmu-biovision") {
            0.07
        } else {
            0.05
        };
        assert!(
            lowest.abs() < tolerance,
            "{}: feet at their lowest {lowest} m",
            e.path.display()
        );
    }
}

#[test]
fn posing_only_the_joints_the_com_reads_changes_no_bit_of_it() {
    // One clip of every skeleton the manifest has (by joint names): the COM and heading joints
    // posed alone (and their ancestors) against the whole skeleton posed, over 11 frames (two
    // batches of the FK's lanes).
    use recoil::mocap::kinematics::{FrameRef, HeadingRule, joint_poses_into, poses_into};
    use recoil::physics::body::BodyModel;
    let m = common::manifest();
    let mut seen = std::collections::HashSet::new();
    let mut pruned = 0;
    for e in &m.clips {
        let c = common::load(&m, &e.path.to_string_lossy());
        if !seen.insert(c.skeleton.names.clone()) {
            continue;
        }
        let (skel, n) = (&c.skeleton, c.joints());
        let body = BodyModel::default_for(skel);
        let rule = HeadingRule::for_skeleton(skel);
        let joints = body.kinematic_joints(skel, &rule.joints());
        assert!(joints.windows(2).all(|w| w[0] < w[1]) && joints[0] == 0);
        for &j in &joints {
            assert!(skel.parents[j].is_none_or(|p| joints.contains(&p)), "{j}");
        }
        for j in body.massive_joints() {
            assert!(
                joints.contains(&j),
                "{}: massive joint {j} not posed",
                e.path.display()
            );
        }
        pruned += usize::from(joints.len() < n);
        let frames: Vec<FrameRef> = (0..11.min(c.frames()))
            .map(|f| FrameRef::of(&c, f * (c.frames() / 11).max(1) % c.frames()))
            .collect();
        let k = frames.len();
        let (mut pos, mut rot) = (
            vec![glam::Vec3::ZERO; k * n],
            vec![glam::Quat::IDENTITY; k * n],
        );
        poses_into(skel, &frames, &mut pos, &mut rot);
        let (mut p2, mut r2) = (
            vec![glam::Vec3::splat(f32::NAN); k * n],
            vec![glam::Quat::from_xyzw(f32::NAN, 0.0, 0.0, 0.0); k * n],
        );
        joint_poses_into(skel, &frames, &joints, &mut p2, &mut r2);
        for f in 0..k {
            for &j in &joints {
                let i = f * n + j;
                assert!(
                    pos[i].to_array().map(f32::to_bits) == p2[i].to_array().map(f32::to_bits)
                        && rot[i].to_array().map(f32::to_bits)
                            == r2[i].to_array().map(f32::to_bits),
                    "{}: frame {f} joint {j}",
                    e.path.display()
                );
            }
            let (a, b) = (f * n, (f + 1) * n);
            let (full, part) = (
                body.com(&pos[a..b], &rot[a..b]),
                body.com(&p2[a..b], &r2[a..b]),
            );
            assert_eq!(
                full.to_array().map(f32::to_bits),
                part.to_array().map(f32::to_bits)
            );
            assert_eq!(
                rule.yaw(&pos[a..b], &rot[a..b]).to_bits(),
                rule.yaw(&p2[a..b], &r2[a..b]).to_bits()
            );
        }
    }
    // The skeletons with fingers, eyes or end joints that carry no mass are posed in part.
    assert!(
        pruned > 0,
        "no skeleton of {} had a joint left out",
        seen.len()
    );
}
