//! Frames per second (one core) of forward kinematics + angular velocities + per-joint angular
//! momenta for the 43-joint CMU skeleton (cmu/walk/07_01.bvh, metres).
//!
//! Measured in thread CPU time (see `cpu_time`).
//!
//! `cargo bench --bench fk_momentum`

use cpu_time::CpuTime;
use criterion::{Criterion, SamplingMode, Throughput, criterion_group, criterion_main};

/// Thread CPU time (ns, from /proc/thread-self/schedstat) as criterion's measurement: on a
/// machine shared with other busy processes, wall time counts their time slices too; CPU time
/// is what one core spends on the code. On an idle core the two agree. Falls back to wall time
/// where schedstat is missing. The kernel updates that counter at scheduler ticks (a few ms),
/// so benches use flat sampling with few, long samples.
mod cpu_time {
    use criterion::measurement::{Measurement, ValueFormatter, WallTime};

    pub struct CpuTime;

    fn now_ns() -> Option<u64> {
        let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
        s.split_whitespace().next()?.parse().ok()
    }

    static WALL: WallTime = WallTime;

    impl Measurement for CpuTime {
        type Intermediate = (Option<u64>, std::time::Instant);
        type Value = u64;
        fn start(&self) -> Self::Intermediate {
            (now_ns(), std::time::Instant::now())
        }
        fn end(&self, i: Self::Intermediate) -> u64 {
            match (i.0, now_ns()) {
                (Some(a), Some(b)) => b.saturating_sub(a),
                _ => i.1.elapsed().as_nanos() as u64,
            }
        }
        fn add(&self, a: &u64, b: &u64) -> u64 {
            a + b
        }
        fn zero(&self) -> u64 {
            0
        }
        fn to_f64(&self, v: &u64) -> f64 {
            *v as f64
        }
        fn formatter(&self) -> &dyn ValueFormatter {
            WALL.formatter()
        }
    }
}

use recoil::mocap::{LoadOptions, Scale, bvh, kinematics};
use recoil::physics::{body::BodyModel, momentum};

fn fk_momentum(c: &mut Criterion<CpuTime>) {
    let path = recoil::mocap::data_dir()
        .expect("shared mocap")
        .join("cmu/walk/07_01.bvh");
    let mut clip = bvh::read_file(path).unwrap();
    clip.apply(&LoadOptions {
        scale: Scale::Fixed(0.01),
        fps: None,
        skip_frames: 1,
        ..Default::default()
    });
    assert_eq!(clip.joints(), 43);
    let body = BodyModel::default_for(&clip.skeleton);
    let mut g = c.benchmark_group("fk_momentum");
    g.sampling_mode(SamplingMode::Flat);
    g.sample_size(10);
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

criterion_group! {
    name = benches;
    // criterion's charts draw text: the embedded font first.
    config = { recoil::cli::plot_fonts().expect("the plot font"); Criterion::default().with_measurement(CpuTime) };
    targets = fk_momentum
}
criterion_main!(benches);
