//! BVH parse throughput (MB/s, one core) on the largest file of the shared captures.
//!
//! Measured in thread CPU time (see `cpu_time`).
//!
//! `cargo bench --bench bvh_parse`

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

use recoil::mocap::bvh;

fn largest_bvh() -> std::path::PathBuf {
    fn walk(dir: &std::path::Path, best: &mut Option<(u64, std::path::PathBuf)>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, best);
            } else if p.extension().is_some_and(|x| x == "bvh") {
                let n = e.metadata().unwrap().len();
                if best.as_ref().is_none_or(|b| n > b.0) {
                    *best = Some((n, p));
                }
            }
        }
    }
    let mut best = None;
    walk(&recoil::mocap::data_dir().expect("shared mocap"), &mut best);
    best.expect("a BVH file").1
}

fn parse(c: &mut Criterion<CpuTime>) {
    let path = largest_bvh();
    let bytes = std::fs::read(&path).unwrap();
    let mut g = c.benchmark_group("bvh_parse");
    g.sampling_mode(SamplingMode::Flat);
    g.sample_size(10);
    g.throughput(Throughput::Bytes(bytes.len() as u64));
    let name = path.file_name().unwrap().to_string_lossy().to_string();
    g.bench_function(name, |b| {
        b.iter(|| bvh::parse(std::hint::black_box(&bytes)).unwrap())
    });
    g.finish();
}

criterion_group! {
    name = benches;
    // criterion's charts draw text: the embedded font first.
    config = { recoil::cli::plot_fonts().expect("the plot font"); Criterion::default().with_measurement(CpuTime) };
    targets = parse
}
criterion_main!(benches);
