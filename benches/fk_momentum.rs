//! Frames per second (one core) of forward kinematics + angular velocities + per-joint angular
//! momenta for the 43-joint CMU skeleton (cmu/walk/07_01.bvh, metres).
//!
//! `cargo bench --bench fk_momentum`

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use recoil::mocap::{LoadOptions, Scale, bvh, kinematics};
use recoil::physics::{body::BodyModel, momentum};

fn fk_momentum(c: &mut Criterion) {
    let path = recoil::mocap::data_dir()
        .expect("shared mocap")
        .join("cmu/walk/07_01.bvh");
    let mut clip = bvh::read_file(path).unwrap();
    clip.apply(&LoadOptions {
        scale: Scale::Fixed(0.01),
        fps: None,
        skip_frames: 1,
    });
    assert_eq!(clip.joints(), 43);
    let body = BodyModel::default_for(&clip.skeleton);
    let mut g = c.benchmark_group("fk_momentum");
    g.throughput(Throughput::Elements(clip.frames() as u64));
    g.bench_function("fk", |b| {
        b.iter(|| kinematics::forward_kinematics(std::hint::black_box(&clip)))
    });
    g.bench_function("fk+omega+momenta", |b| {
        b.iter(|| {
            let poses = kinematics::forward_kinematics(std::hint::black_box(&clip));
            let omega =
                kinematics::angular_velocities(&poses.orientations, poses.joints, clip.frame_time);
            momentum::joint_momenta(&body, &poses, &omega)
        })
    });
    g.finish();
}

criterion_group!(benches, fk_momentum);
criterion_main!(benches);
