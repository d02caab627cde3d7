//! Helpers shared by the benchmarks.
// Each bench includes this file as its own module and uses only some of the helpers.
#![allow(dead_code)]

use std::time::Instant;

use hdrhistogram::Histogram;

/// The benches allocate through the server binary's allocator (src/main.rs), so their figures
/// are what `recoil serve` spends.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Runs `f` up to 3,000 times (at most 20 s) and prints p50, p99 and max of one call.
pub fn percentiles(name: &str, mut f: impl FnMut(usize)) {
    let mut h = Histogram::<u64>::new(3).unwrap();
    let start = Instant::now();
    for i in 0..3000 {
        let t = Instant::now();
        f(i);
        h.record(t.elapsed().as_nanos() as u64).unwrap();
        if start.elapsed().as_secs() > 20 {
            break;
        }
    }
    println!(
        "{name}: n={} p50={:.1} µs p99={:.1} µs max={:.1} µs",
        h.len(),
        h.value_at_quantile(0.5) as f64 / 1e3,
        h.value_at_quantile(0.99) as f64 / 1e3,
        h.max() as f64 / 1e3
    );
}

/// The database of `RECOIL_BENCH_DB`, when set.
pub fn database_index() -> Option<recoil::engine::index::Index> {
    let path = std::env::var_os("RECOIL_BENCH_DB")?;
    let rt = tokio::runtime::Runtime::new().unwrap();
    Some(rt.block_on(async {
        let pool = recoil::store::open(std::path::Path::new(&path))
            .await
            .unwrap();
        let index = recoil::store::load_index(&pool).await.unwrap();
        pool.close().await;
        index
    }))
}

/// The `i`-th push of a bench run: the four directions, four exertions and three strengths in
/// turn.
pub fn push(i: usize) -> recoil::engine::Perturbation {
    use recoil::labels::{Direction, Exertion};
    let d = Direction::ALL[i % 4].unit_force();
    recoil::engine::Perturbation {
        joint: Exertion::ALL[(i / 4) % 4],
        force: d * (100.0 + (i % 3) as f32 * 150.0),
        frame: recoil::engine::ForceFrame::Heading,
        duration: 0.1,
        intended_path: Vec::new(),
    }
}

/// `idx` with every event `n` times (distinct groups): the "100× database" of the figures.
pub fn replicate(idx: &recoil::engine::index::Index, n: usize) -> recoil::engine::index::Index {
    let mut events = Vec::with_capacity(idx.events.len() * n);
    for r in 0..n {
        for e in &idx.events {
            let mut e = e.clone();
            e.id = events.len() as i64;
            e.group = format!("{}#{r}", e.group);
            events.push(e);
        }
    }
    recoil::engine::index::Index::build(idx.clips.clone(), events)
}
