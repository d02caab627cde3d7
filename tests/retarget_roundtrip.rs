//! Retargeting on real captures: a LAFAN1 walk onto CMU's skeleton and back (joint position
//! error), and how far a foot planted in the source slides on the target.

#[path = "foundation_common.rs"]
mod common;

use std::sync::Arc;

use glam::{Quat, Vec3};
use recoil::mocap::kinematics::pose_into;
use recoil::mocap::names::{Role, Side};
use recoil::mocap::retarget::Retarget;
use recoil::mocap::{Skeleton, footlock, roles};

fn fk(s: &Skeleton, root: Vec3, rot: &[Quat]) -> Vec<Vec3> {
    let (mut p, mut g) = (vec![Vec3::ZERO; s.len()], vec![Quat::IDENTITY; s.len()]);
    pose_into(s, root, rot, None, &mut p, &mut g);
    p
}

#[test]
fn lafan1_to_cmu_and_back() {
    let m = common::manifest();
    let src = common::load(&m, "lafan1/segments/walk1_subject1_walk2.bvh");
    let cmu = common::load(&m, "cmu/walk/07_01.bvh");
    // The target at the source's size, as a session would have it.
    let mut t = (*cmu.skeleton).clone();
    t.scale(roles::leg_length(&src.skeleton).unwrap() / roles::leg_length(&t).unwrap());
    let (a, b) = (src.skeleton.clone(), Arc::new(t));
    let there = Retarget::new(a.clone(), b.clone());
    let back = Retarget::new(b.clone(), a.clone());
    let (mut sum, mut n, mut worst) = (0.0f32, 0usize, 0.0f32);
    let foot_of = |s: &Skeleton, side| roles::solve(s).find(Role::Foot, side).unwrap();
    let feet = [Side::Left, Side::Right].map(|sd| (foot_of(&a, sd), foot_of(&b, sd)));
    let mut tracks: Vec<[(Vec3, Vec3); 2]> = Vec::new();
    let mut target_frames: Vec<(Vec3, Vec<Quat>)> = Vec::new();
    for f in (0..src.frames()).step_by(2) {
        let (root, rot) = (src.root_translation[f], src.frame_rotations(f));
        let (tr, tl) = there.to_target(root, rot);
        let (sr, sl) = back.to_target(tr, &tl);
        let (p0, p1) = (fk(&a, root, rot), fk(&a, sr, &sl));
        for (x, y) in p0.iter().zip(&p1) {
            let e = (*x - *y).length();
            sum += e;
            n += 1;
            worst = worst.max(e);
        }
        let pt = fk(&b, tr, &tl);
        tracks.push(feet.map(|(s, t)| (p0[s], pt[t])));
        target_frames.push((tr, tl));
    }
    // The foot lock: contacts from the source's ankles, held on the target by two-bone IK.
    let dt = 2.0 * src.frame_time;
    let leg = roles::leg_length(&a).unwrap();
    let ankles: Vec<[Vec3; 2]> = tracks.iter().map(|t| [t[0].0, t[1].0]).collect();
    let planted_src = footlock::contacts(&ankles, dt, leg);
    let legs = footlock::legs(&roles::solve(&b)).unwrap();
    footlock::lock(&b, legs, &mut target_frames, &planted_src);
    let locked: Vec<[Vec3; 2]> = target_frames
        .iter()
        .map(|(r, l)| {
            let p = fk(&b, *r, l);
            [p[feet[0].1], p[feet[1].1]]
        })
        .collect();
    let mean = sum / n as f32;
    // Planted: the source foot moves under 0.15 m/s horizontally and is within 3 cm of its
    // lowest height; the slide is the target foot's horizontal travel over those frames.
    let flat = |v: Vec3| Vec3::new(v.x, 0.0, v.z);
    let (mut slide_t, mut slide_s, mut slide_l, mut planted) = (0.0f32, 0.0f32, 0.0f32, 0usize);
    for side in 0..2 {
        let low = tracks.iter().map(|t| t[side].0.y).fold(f32::MAX, f32::min);
        for (i, w) in tracks.windows(2).enumerate() {
            let (s0, s1) = (w[0][side].0, w[1][side].0);
            if flat(s1 - s0).length() / dt < 0.15 && s0.y < low + 0.03 {
                planted += 1;
                slide_s += flat(s1 - s0).length();
                slide_t += flat(w[1][side].1 - w[0][side].1).length();
                slide_l += flat(locked[i + 1][side] - locked[i][side]).length();
            }
        }
    }
    eprintln!(
        "LAFAN1 -> CMU -> LAFAN1 over {} frames: joint error mean {:.2} cm, worst {:.2} cm; \
         planted-foot slide per planted frame: source {:.2} mm, target {:.2} mm, target with \
         the foot lock {:.2} mm ({planted} frames)",
        tracks.len(),
        mean * 100.0,
        worst * 100.0,
        slide_s / planted as f32 * 1000.0,
        slide_t / planted as f32 * 1000.0,
        slide_l / planted as f32 * 1000.0
    );
    assert!(mean < 0.05, "mean round-trip error {mean} m");
    assert!(planted > 50, "{planted} planted frames");
    assert!(
        slide_t / (planted as f32) < 0.01,
        "target feet slide {slide_t} m over {planted} frames"
    );
    // With the lock the target's planted feet slide no more than the source's own.
    assert!(
        slide_l <= slide_s.max(1e-3),
        "locked target feet slide {slide_l} m, source {slide_s} m"
    );
}
