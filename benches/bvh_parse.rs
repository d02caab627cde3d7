//! BVH parse throughput (MB/s, one core) on the largest file of the shared captures.
//!
//! `cargo bench --bench bvh_parse`

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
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

fn parse(c: &mut Criterion) {
    let path = largest_bvh();
    let bytes = std::fs::read(&path).unwrap();
    let mut g = c.benchmark_group("bvh_parse");
    g.throughput(Throughput::Bytes(bytes.len() as u64));
    g.sample_size(20);
    let name = path.file_name().unwrap().to_string_lossy().to_string();
    g.bench_function(name, |b| {
        b.iter(|| bvh::parse(std::hint::black_box(&bytes)).unwrap())
    });
    g.finish();
}

criterion_group!(benches, parse);
criterion_main!(benches);
