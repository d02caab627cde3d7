//! A whole push alone (classify, predict, locate, retrieve, blend), for the push-cost figures
//! and for profiling (`--profile-time N` runs one function under criterion without analysis):
//! - `push: playhead` — sessions playing every stored clip that has subsets (as
//!   `benches/engine.rs` does), replies at the clip's rate,
//! - `push: playhead, replies at 30 Hz` — the same sessions asking for 30 Hz replies
//!   (`Playhead.frame_rate`),
//! - `push: streamed poses` — sessions that streamed 2 s of poses at 30 Hz from the longest clip
//!   of each skeleton kind (what `recoil loadgen` does),
//! - `push: streamed poses, 100x database` — the same on the database with every event
//!   replicated 100 times (35,200 events).
//!
//! `RECOIL_PUSH_COUNT=N` makes N streamed pushes and stops, for instruction counts:
//! `valgrind --tool=callgrind --collect-atstart=no --toggle-collect='recoil::engine::react::react'`
//! (add `--cache-sim=yes --LL=8388608,16,64` for the memory a push reads, in cache misses).
//!
//! The bench's back-to-back pushes on a few sessions keep caches and branch predictors warm,
//! and a server's do not: the bench's LAFAN1 sessions cost ~110–170 µs of thread CPU a push,
//! where `recoil serve` spends ~290–410 µs of its engine threads' CPU on the same clip and push
//! even at 100 sessions (`recoil loadgen --sessions 100 --perturb-every 0.2`), and this bench
//! with its caches evicted before each push ~400–590 µs. What cools the server's was not
//! established: with its engine threads on a core of their own the server's figure hardly moved
//! (−4 %). So, for the streamed pushes of `RECOIL_PUSH_COUNT` and `RECOIL_PUSH_BY_SESSION`:
//! - `RECOIL_PUSH_COLD=MB` writes MB mebibytes before each push (outside the timing), evicting
//!   the caches (64 is beyond any cache here);
//! - `RECOIL_PUSH_ENDS=N` streams each kind's clip ending at N points spread over it (default
//!   3: 0.3, 0.5 and 0.7 of it);
//! - `RECOIL_PUSH_JOINTS=J` keeps the sessions of J-joint skeletons alone (22: LAFAN1's, what
//!   `recoil loadgen` streams);
//! - `RECOIL_PUSH_ROWS=N` prints N sessions of `RECOIL_PUSH_BY_SESSION` (default 12).
//!
//! The index is the database of `RECOIL_BENCH_DB` (the sample database of
//! `recoil db build-sample`); without it the bench does nothing. Besides criterion's means,
//! prints p50/p99 (HDR histogram, bounded iterations).

#[path = "common.rs"]
mod common;

use std::hint::black_box;
use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use recoil::engine::index::{Index, IndexHandle};
use recoil::engine::{Engine, EngineConfig, Pose, Session};

/// Clips (positions in the index) of skeleton kinds with subsets.
fn searchable(idx: &Index) -> Vec<usize> {
    (0..idx.clips.len())
        .filter(|&c| idx.subsets_of(&idx.clips[c].topology).next().is_some())
        .collect()
}

/// Sessions playing every stored clip that has subsets, replies at `rate` frames per second
/// (`None`: the clip's own).
fn playhead_sessions(engine: &Engine, rate: Option<f32>) -> Vec<Session> {
    let idx = engine.index.load();
    searchable(&idx)
        .into_iter()
        .map(|c| {
            let mut s = engine.session(&idx.clips[c].topology, 70.0, 1.78).unwrap();
            let t = (idx.clips[c].clip.duration() * 0.5).min(3.0);
            s.set_playhead_at_rate(c, t, idx.clips.len(), rate).unwrap();
            s
        })
        .collect()
}

/// A measuring knob of the environment (module docs), if set and a number.
fn knob<T: std::str::FromStr>(name: &str) -> Option<T> {
    std::env::var(name).ok().and_then(|v| v.parse().ok())
}

/// `RECOIL_PUSH_COLD` mebibytes, written before each push to evict the caches.
struct Evictor(Vec<u8>);

impl Evictor {
    fn from_env() -> Self {
        Self(vec![
            1u8;
            knob::<usize>("RECOIL_PUSH_COLD").unwrap_or(0) << 20
        ])
    }

    fn evict(&mut self) {
        for (k, b) in self.0.iter_mut().enumerate().step_by(64) {
            *b = b.wrapping_add(k as u8);
        }
        black_box(&self.0);
    }
}

/// Per skeleton kind, sessions that streamed 2 s of its longest clip at 30 Hz, ending at a few
/// points of the clip (`RECOIL_PUSH_ENDS`), of every kind or of `RECOIL_PUSH_JOINTS` joints.
fn streamed_sessions(engine: &Engine) -> Vec<Session> {
    let idx = engine.index.load();
    let mut kinds: Vec<&str> = searchable(&idx)
        .into_iter()
        .map(|c| idx.clips[c].topology.as_str())
        .collect();
    kinds.sort();
    kinds.dedup();
    let joints: Option<usize> = knob("RECOIL_PUSH_JOINTS");
    let ends: Vec<f32> = match knob::<usize>("RECOIL_PUSH_ENDS") {
        Some(n) => (1..=n).map(|i| i as f32 / (n + 1) as f32).collect(),
        None => vec![0.3, 0.5, 0.7],
    };
    let mut out = Vec::new();
    for kind in kinds {
        let c = (0..idx.clips.len())
            .filter(|&c| idx.clips[c].topology == kind)
            .max_by_key(|&c| idx.clips[c].clip.frames())
            .unwrap();
        let clip = &idx.clips[c].clip;
        if joints.is_some_and(|j| j != clip.joints()) {
            continue;
        }
        let step = ((1.0 / 30.0 / clip.frame_time).round() as usize).max(1);
        let span = (2.0 / clip.frame_time) as usize;
        for &end in &ends {
            let last = ((clip.frames() as f32 * end) as usize).max(span + 1);
            if last >= clip.frames() {
                continue;
            }
            let mut s = engine.session(kind, 70.0, 1.78).unwrap();
            for f in (last - span..=last).step_by(step) {
                s.push_pose(Pose {
                    time: f as f64 * clip.frame_time as f64,
                    root: clip.root_translation[f],
                    rotations: clip.frame_rotations(f).to_vec(),
                })
                .unwrap();
            }
            out.push(s);
        }
    }
    out
}

fn bench(c: &mut Criterion) {
    if !std::env::args().any(|a| a == "--bench" || a.starts_with("--profile-time")) {
        return;
    }
    let Some(idx) = common::database_index() else {
        println!("push: set RECOIL_BENCH_DB to the sample database");
        return;
    };
    let engine = Engine::new(Arc::new(IndexHandle::new(idx)), EngineConfig::default());
    // Built with the snapshot in a server (`server::Snapshot::new`), not by the first push that
    // needs another kind's pushes.
    engine.index.load().pooled();
    let playhead = playhead_sessions(&engine, None);
    let playhead30 = playhead_sessions(&engine, Some(30.0));
    let streamed = streamed_sessions(&engine);
    println!(
        "push: {} playhead sessions, {} streamed sessions",
        playhead.len(),
        streamed.len()
    );
    // `RECOIL_PUSH_COUNT=N`: N pushes on the streamed sessions, round robin, and nothing else:
    // for counting instructions (`valgrind --tool=callgrind`), which unlike times do not move
    // with the host's load, so two builds compare in one run each.
    if let Some(n) = knob::<usize>("RECOIL_PUSH_COUNT") {
        let mut cold = Evictor::from_env();
        for i in 0..n {
            cold.evict();
            black_box(
                engine
                    .react(&streamed[i % streamed.len()], &common::push(i))
                    .unwrap(),
            );
        }
        println!("push: {n} pushes on the streamed sessions");
        return;
    }
    // The same streamed sessions on the 100× database (every event replicated 100 times).
    let big = Engine::new(
        Arc::new(IndexHandle::new(common::replicate(
            &engine.index.load(),
            100,
        ))),
        EngineConfig::default(),
    );
    big.index.load().pooled();
    let streamed_big = streamed_sessions(&big);
    if let Some(path) = std::env::var_os("RECOIL_PUSH_DUMP") {
        let path = std::path::Path::new(&path);
        dump(&engine, &[&playhead, &streamed], path);
        // The 100× database's reactions beside it (its retrieval scans 100× the events).
        let mut big_path = path.as_os_str().to_owned();
        big_path.push(".100x");
        dump(&big, &[&streamed_big], std::path::Path::new(&big_path));
        return;
    }
    if let Some(which) = std::env::var_os("RECOIL_PUSH_BY_SESSION") {
        let groups = [
            ("playhead", &playhead),
            ("playhead30", &playhead30),
            ("streamed", &streamed),
        ];
        let groups: Vec<_> = groups
            .into_iter()
            .filter(|(name, _)| which == *name || which == "all")
            .collect();
        by_session(&engine, &groups);
        if which == "streamed100x" || which == "all" {
            by_session(&big, &[("streamed100x", &streamed_big)]);
        }
        return;
    }
    let profiling = std::env::args().any(|a| a.starts_with("--profile-time"));
    // criterion's name filter, for the percentiles too: a substring, or with a trailing `$`
    // the whole name.
    let args: Vec<String> = std::env::args().skip(1).collect();
    let filter = args
        .iter()
        .enumerate()
        .find(|(i, a)| !a.starts_with('-') && (*i == 0 || args[i - 1] != "--profile-time"))
        .map(|(_, a)| a.clone());
    let wanted = |name: &str| match filter.as_deref() {
        None => true,
        Some(f) => match f.strip_suffix('$') {
            Some(whole) => name == whole,
            None => name.contains(f),
        },
    };
    for (name, engine, sess) in [
        ("push: playhead", &engine, &playhead),
        ("push: playhead, replies at 30 Hz", &engine, &playhead30),
        ("push: streamed poses", &engine, &streamed),
        ("push: streamed poses, 100x database", &big, &streamed_big),
    ] {
        if !wanted(name) {
            continue;
        }
        c.bench_function(name, |b| {
            let mut i = 0;
            b.iter(|| {
                i += 1;
                black_box(
                    engine
                        .react(&sess[i % sess.len()], &common::push(i))
                        .unwrap(),
                )
            })
        });
        if !profiling {
            common::percentiles(name, |i| {
                black_box(
                    engine
                        .react(&sess[i % sess.len()], &common::push(i))
                        .unwrap(),
                );
            });
            cpu_percentiles(name, |i| {
                black_box(
                    engine
                        .react(&sess[i % sess.len()], &common::push(i))
                        .unwrap(),
                );
            });
        }
    }
}

/// This thread's CPU time (ns): unlike wall time, not stretched while other processes hold the
/// cores (the machine's two cores are shared with builds).
fn thread_cpu_ns() -> u64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid timespec for the call to fill.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

/// [`common::percentiles`] in thread CPU time.
fn cpu_percentiles(name: &str, mut f: impl FnMut(usize)) {
    let mut h = hdrhistogram::Histogram::<u64>::new(3).unwrap();
    let start = std::time::Instant::now();
    for i in 0..3000 {
        let t = thread_cpu_ns();
        f(i);
        h.record(thread_cpu_ns() - t).unwrap();
        if start.elapsed().as_secs() > 20 {
            break;
        }
    }
    println!(
        "{name} (thread CPU time): n={} mean={:.1} µs p50={:.1} µs p99={:.1} µs max={:.1} µs",
        h.len(),
        h.mean() / 1e3,
        h.value_at_quantile(0.5) as f64 / 1e3,
        h.value_at_quantile(0.99) as f64 / 1e3,
        h.max() as f64 / 1e3
    );
}

/// Per session (`RECOIL_PUSH_BY_SESSION=playhead`, `playhead30`, `streamed`, `streamed100x` (the
/// 100× database) or `all`): its
/// skeleton kind's joint count, frames per second, the mean thread CPU time of 48 pushes and the
/// mean of each stage's timing, the slowest sessions first (where the p99 comes from).
fn by_session(engine: &Engine, groups: &[(&str, &Vec<Session>)]) {
    for (name, sess) in groups {
        // A warm-up push on every session first (the first pushes of a run fill caches and
        // the allocator's pages, which would be charged to the first session).
        for s in sess.iter() {
            black_box(engine.react(s, &common::push(0)).unwrap());
        }
        let mut rows = Vec::new();
        let mut cold = Evictor::from_env();
        for (k, s) in sess.iter().enumerate() {
            let (mut cpu, mut st) = (0u64, [0u64; 6]);
            let mut fps = 0.0;
            for i in 0..48 {
                cold.evict();
                let t = thread_cpu_ns();
                let r = black_box(engine.react(s, &common::push(i)).unwrap());
                cpu += thread_cpu_ns() - t;
                let tm = &r.timings;
                for (a, b) in st.iter_mut().zip([
                    tm.motion_us,
                    tm.classify_us,
                    tm.predict_us,
                    tm.locate_us,
                    tm.retrieve_us,
                    tm.blend_us,
                ]) {
                    *a += b;
                }
                fps = 1.0 / r.frame_time;
            }
            rows.push((cpu / 48, k, s.skeleton.len(), fps, st.map(|v| v / 48)));
        }
        rows.sort_by_key(|r| std::cmp::Reverse(r.0));
        println!(
            "{name}: session joints fps cpu_us | motion classify predict locate retrieve blend (us)"
        );
        for (cpu, k, j, fps, st) in rows.iter().take(knob("RECOIL_PUSH_ROWS").unwrap_or(12)) {
            println!(
                "  {k:4} {j:3} {fps:5.0} {:7.1} | {:?}",
                *cpu as f64 / 1e3,
                st
            );
        }
    }
}

/// Writes every value of the reactions to a fixed set of pushes, one line a reaction, so two
/// builds can be compared (`RECOIL_PUSH_DUMP=FILE`, and `FILE.100x` for the 100× database): f32s
/// printed exactly.
fn dump(engine: &Engine, groups: &[&Vec<Session>], path: &std::path::Path) {
    use std::fmt::Write;
    let mut out = String::new();
    for (g, sess) in groups.iter().enumerate() {
        // Every 16th playhead session (all streamed ones), 12 pushes each.
        let every = if sess.len() > 50 { 16 } else { 1 };
        for (k, s) in sess.iter().enumerate().step_by(every) {
            for i in 0..12 {
                let r = engine.react(s, &common::push(i)).unwrap();
                let q = &r.retrieval;
                write!(
                    out,
                    "{g} {k} {i} motion={:?} dl={:?} ft={:?} ev={} sub={} fb={:?} score={:?} cost={:?} n={} layered={} ru={:?}",
                    r.motion, r.delta_l, r.frame_time, q.event_id, q.subset, q.fallback_from,
                    q.score, q.cost, q.candidates, q.layered, q.runner_ups
                )
                .unwrap();
                for (tag, poses) in [("P", &r.predicted), ("C", &r.continuation)] {
                    write!(out, " {tag}{}", poses.len()).unwrap();
                    for p in poses.iter() {
                        write!(out, " {:?} {:?}", p.time, p.root.to_array()).unwrap();
                        for q in &p.rotations {
                            write!(out, " {:?}", q.to_array()).unwrap();
                        }
                    }
                }
                out.push('\n');
            }
        }
    }
    std::fs::write(path, out).unwrap();
    println!("push: reactions written to {}", path.display());
}

criterion_group! {
    name = benches;
    // criterion's charts draw text: the embedded font first.
    config = { recoil::cli::plot_fonts().expect("the plot font"); Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3)).warm_up_time(std::time::Duration::from_secs(1)) };
    targets = bench
}
criterion_main!(benches);
