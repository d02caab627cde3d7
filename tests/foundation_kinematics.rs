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
