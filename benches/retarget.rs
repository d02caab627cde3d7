//! Cost of retargeting one pose each way for a client skeleton the database does not hold
//! (Animated Drawings, 27 joints) onto CMU's 43-joint kind: what a session with its own
//! skeleton adds per streamed pose (`to_target`) and per reply frame (`to_source`), and the
//! one-off mapping (`Retarget::new`, cached per skeleton hash by the server).
//!
//! `cargo bench --bench retarget`

#[path = "common.rs"]
mod common;

use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use recoil::mocap::manifest::Manifest;
use recoil::mocap::retarget::Retarget;
use recoil::mocap::{Clip, bvh, footlock, kinematics, roles};

fn load(rel: &str) -> Clip {
    let mut m = Manifest::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/mocap-sample.toml"
    )))
    .expect("manifest");
    m.root = Some(recoil::mocap::data_dir().expect("shared mocap data"));
    let e = m
        .clips
        .iter()
        .find(|e| e.path.to_string_lossy() == rel)
        .expect("entry");
    let mut c = bvh::read_file(m.resolve(e)).expect("clip");
    c.apply(&m.load_options(e));
    c
}

fn bench(c: &mut Criterion) {
    let client = load("animdrawings/walk/walk.bvh");
    let kind = load("cmu/walk/07_01.bvh");
    let r = Retarget::new(client.skeleton.clone(), Arc::clone(&kind.skeleton));
    let f = client.frames() / 2;
    let (root, rot) = (
        client.root_translation[f],
        client.frame_rotations(f).to_vec(),
    );
    let (tr, tl) = r.to_target(root, &rot);
    c.bench_function("retarget/new (27 -> 43 joints)", |b| {
        b.iter(|| Retarget::new(client.skeleton.clone(), Arc::clone(&kind.skeleton)))
    });
    c.bench_function("retarget/to_target one pose", |b| {
        b.iter(|| r.to_target(root, &rot))
    });
    c.bench_function("retarget/to_source one pose", |b| {
        b.iter(|| r.to_source(tr, &tl, Some(&rot)))
    });
    // A reply: 49 predicted + 62 continuation frames, as loadgen's pushes get.
    c.bench_function("retarget/a reply of 111 frames", |b| {
        b.iter(|| {
            for _ in 0..111 {
                std::hint::black_box(r.to_source(tr, &tl, Some(&rot)));
            }
        })
    });
    // The same reply as a session makes it: each frame mapped, then the client's lowest foot
    // found from the mapped orientations (the floor clamp).
    let feet: Vec<usize> = (0..client.skeleton.len())
        .filter(|&j| {
            let n = client.skeleton.names[j].to_lowercase();
            n.contains("foot") || n.contains("toe")
        })
        .collect();
    common::percentiles(
        "retarget/a reply of 111 frames with the floor clamp",
        |_| {
            for _ in 0..111 {
                let m = r.map_to_source(tr, &tl, Some(&rot));
                let low = feet
                    .iter()
                    .map(|&j| kinematics::joint_position(&client.skeleton, m.root, &m.global, j).y)
                    .fold(f32::MAX, f32::min);
                std::hint::black_box((m, low));
            }
        },
    );
    // The foot lock of a reply: contacts from the kind's ankles, two-bone IK on the client's
    // legs where they are planted (a walk's reply has a foot down most of the time).
    let legs = footlock::legs(&roles::solve(&client.skeleton)).expect("legs");
    let kind_legs = footlock::legs(&roles::solve(&kind.skeleton)).expect("legs");
    let (kf0, n) = (kind.frames() / 3, 111.min(kind.frames() / 2));
    let poses: Vec<(glam::Vec3, Vec<glam::Quat>)> = (kf0..kf0 + n)
        .map(|f| {
            r.to_source(
                kind.root_translation[f],
                kind.frame_rotations(f),
                Some(&rot),
            )
        })
        .collect();
    let ankles: Vec<[glam::Vec3; 2]> = (kf0..kf0 + n)
        .map(|f| {
            let (p, _) = kinematics::frame_pose(&kind, f);
            kind_legs.map(|l| p[l[2]])
        })
        .collect();
    let leg = roles::leg_length(&kind.skeleton).expect("leg");
    let planted = footlock::contacts(&ankles, kind.frame_time, leg);
    let held = planted.iter().flatten().filter(|&&p| p).count();
    common::percentiles(
        &format!("retarget/foot lock of a {n}-frame reply ({held} planted foot-frames)"),
        |_| {
            let mut frames = poses.clone();
            footlock::lock(&client.skeleton, legs, &mut frames, &planted);
            std::hint::black_box(frames);
        },
    );
}

criterion_group! {
    name = benches;
    // criterion's charts draw text: the embedded font first.
    config = { recoil::cli::plot_fonts().expect("the plot font"); Criterion::default() };
    targets = bench
}
criterion_main!(benches);
