//! Push simulation speed: simulated seconds per wall second on one core, 22-joint LAFAN1 body
//! (walk, 30 fps → 8 physics steps per frame at 240 Hz) and 43-joint CMU body (120 Hz).

use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::Vec3;
use recoil::labels::Exertion;
use recoil::mocap::{Clip, LoadOptions, Scale, bvh};
use recoil::physics::body::BodyModel;
use recoil::physics::sim::{PushSpec, SimConfig, simulate_push};

fn load(rel: &str, skip: usize) -> Clip {
    let dir = recoil::mocap::data_dir().expect("shared mocap data");
    let mut c = bvh::read_file(dir.join(rel)).expect("clip");
    c.apply(&LoadOptions {
        scale: Scale::Fixed(0.01),
        fps: None,
        skip_frames: skip,
        ..Default::default()
    });
    c
}

fn bench(c: &mut Criterion) {
    let cfg = SimConfig::default();
    let mut g = c.benchmark_group("simulate_push");
    g.measurement_time(Duration::from_secs(8)).sample_size(10);
    for (name, rel, skip, frame) in [
        (
            "lafan1_walk_22_joints",
            "lafan1/segments/walk1_subject1_walk2.bvh",
            0,
            60,
        ),
        ("cmu_walk_43_joints", "cmu/walk/07_01.bvh", 1, 110),
    ] {
        let clip = load(rel, skip);
        let body = BodyModel::default_for(&clip.skeleton);
        let push = PushSpec {
            frame,
            exertion: Exertion::Back,
            impulse: 20.0,
            direction: Vec3::NEG_Z,
            duration: 0.1,
        };
        let secs = simulate_push(&clip, &body, &push, &cfg)
            .expect("simulates")
            .clip
            .duration();
        // Throughput in simulated milliseconds per iteration: criterion's "elem/s" / 1000 is
        // simulated seconds per wall second.
        g.throughput(Throughput::Elements((secs * 1000.0) as u64));
        g.bench_function(name, |b| {
            b.iter(|| simulate_push(&clip, &body, &push, &cfg).expect("simulates"))
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    // criterion's charts draw text: the embedded font first.
    config = { recoil::cli::plot_fonts().expect("the plot font"); Criterion::default() };
    targets = bench
}
criterion_main!(benches);
