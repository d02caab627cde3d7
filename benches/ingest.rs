//! Store benchmarks (data: the shared real captures, `mocap::data_dir()`):
//! - `ingest/cmu_walk_run`: end-to-end ingest (read, hash, parse, FK, momenta, SQLite write) of
//!   the 20 CMU walk + run captures into a fresh database; throughput in frames.
//! - `load_index/sample` and `load_index/sample_x100`: the sample database's real captures plus a
//!   STAND-IN labelled set (one made-up push per second of every clip, until the simulated set
//!   lands), loaded into the engine's index; then the same with every event copied 100×.
//!   Memory per event and heap totals are printed once per database.
//!
//! `cargo bench --bench ingest -- --measurement-time 5` (2 cores shared: run it once).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use recoil::labels::{Direction, Exertion, Strength};
use recoil::mocap::manifest::{Manifest, PerturbationLabel};
use recoil::store::{self, IngestOptions, ingest::NoProgress};

fn data() -> PathBuf {
    std::fs::canonicalize(recoil::mocap::data_dir().expect("shared mocap (RECOIL_MOCAP_DIR)"))
        .unwrap()
}

fn bench_ingest(c: &mut Criterion) {
    let rt = tokio::runtime::Runtime::new().unwrap();
    let d = data();
    let files = store::ingest::collect_files(&[d.join("cmu/walk"), d.join("cmu/run")]).unwrap();
    let manifest = store::sample::sample_manifest(&d).unwrap();
    let opts = IngestOptions {
        manifest: Some(manifest),
        ..Default::default()
    };
    let tmp = tempfile::tempdir().unwrap();
    let frames = rt.block_on(async {
        let pool = store::open(&tmp.path().join("probe.db")).await.unwrap();
        let r = store::ingest(&pool, &files, &opts, Arc::new(NoProgress));
        r.await.unwrap().frames
    });
    let mut g = c.benchmark_group("ingest");
    g.sample_size(10).throughput(Throughput::Elements(frames));
    let mut n = 0;
    g.bench_function("cmu_walk_run", |b| {
        b.iter(|| {
            n += 1;
            let db = tmp.path().join(format!("i{n}.db"));
            rt.block_on(async {
                let pool = store::open(&db).await.unwrap();
                let r = store::ingest(&pool, &files, &opts, Arc::new(NoProgress));
                assert_eq!(r.await.unwrap().frames, frames);
                pool.close().await;
            })
        })
    });
    g.finish();
}

/// The sample manifest with one stand-in push per second of each clip, labels cycling.
fn stand_in_labels(d: &Path) -> Manifest {
    let mut m = store::sample::sample_manifest(d).unwrap();
    let root = m.root.clone().unwrap();
    let mut k = 0usize;
    for c in &mut m.clips {
        let clip = recoil::mocap::bvh::read_file(root.join(&c.path)).unwrap();
        let fps = c.fps.unwrap_or(clip.fps()).round() as usize;
        let frames = clip.frames().saturating_sub(c.skip_frames.unwrap_or(0) + 1);
        let mut f = fps / 2;
        while f < frames {
            let dir = Direction::ALL[k % 4];
            let s = Strength::ALL[(k / 4) % 3];
            c.perturbations.push(PerturbationLabel {
                frame: f,
                exertion: Exertion::ALL[(k / 12) % 4],
                strength: s,
                direction: dir,
                force: (dir.unit_force() * s.nominal_impulse() * 10.0).to_array(),
                duration: 0.1,
                impulse: s.nominal_impulse(),
                seed: None,
            });
            k += 1;
            f += fps;
        }
    }
    m
}

fn bench_load(c: &mut Criterion) {
    let rt = tokio::runtime::Runtime::new().unwrap();
    let d = data();
    let tmp = tempfile::tempdir().unwrap();
    let m = stand_in_labels(&d);
    let files = store::ingest::manifest_files(&m);
    // RECOIL_BENCH_DB: measure a copy of that database (the sample of `recoil db build-sample`)
    // instead of the stand-in one.
    let given = std::env::var_os("RECOIL_BENCH_DB").map(std::path::PathBuf::from);
    let pool = rt.block_on(async {
        if let Some(db) = &given {
            let copy = tmp.path().join("given.db");
            std::fs::copy(db, &copy).unwrap();
            eprintln!("load_index on a copy of {}", db.display());
            return store::open(&copy).await.unwrap();
        }
        let pool = store::open(&tmp.path().join("sample.db")).await.unwrap();
        let o = IngestOptions {
            manifest: Some(m),
            ..Default::default()
        };
        let r = store::ingest(&pool, &files, &o, Arc::new(NoProgress))
            .await
            .unwrap();
        assert!(r.ok(), "{:?}", r.failed);
        pool
    });
    let mut g = c.benchmark_group("load_index");
    g.sample_size(10);
    // `cargo test --all-targets` runs benches once without `--bench`: keep that quick (2×).
    let big = if std::env::args().any(|a| a == "--bench") {
        100
    } else {
        2
    };
    for (name, factor) in [("sample", 1), ("sample_x100", big)] {
        let (_, s) = rt.block_on(async {
            if factor > 1 {
                store::replicate_events(&pool, factor).await.unwrap();
            }
            store::load_index_with_stats(&pool).await.unwrap()
        });
        eprintln!(
            "{name} ({factor}x): {} clips, {} events, {} subsets; heap {:.1} MB; {:.0} B/event; load {:.0} ms (fetch {:.0} ms)",
            s.clips,
            s.events,
            s.subsets,
            s.heap_bytes as f64 / 1e6,
            s.bytes_per_event,
            s.elapsed.as_secs_f64() * 1e3,
            s.fetch.as_secs_f64() * 1e3
        );
        g.bench_function(name, |b| {
            b.iter(|| rt.block_on(store::load_index(&pool)).unwrap())
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    // criterion's charts draw text: the embedded font first.
    config = { recoil::cli::plot_fonts().expect("the plot font"); Criterion::default() };
    targets = bench_ingest, bench_load
}
criterion_main!(benches);
