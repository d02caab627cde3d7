//! Helpers shared by the benchmarks.

use std::time::Instant;

use hdrhistogram::Histogram;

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
