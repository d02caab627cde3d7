//! Engine latency: retrieval (eq. 8 over the located subset) and a whole push (classify,
//! predict, locate, retrieve, blend), on an index of real LAFAN1 captures with events spread
//! over every subset; then the same on a 100× replicated index, against the whole-database scan.
//!
//! Besides criterion's means, prints p50/p99 (HDR histogram, bounded iterations).
//!
//! With `RECOIL_BENCH_DB=recoil.db` the index is the given database (the sample database of
//! `recoil db build-sample`) instead, and the 100× index replicates its events in memory.

#[path = "common.rs"]
mod common;

use std::hint::black_box;
use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use hdrhistogram::Histogram;
use recoil::engine::index::{ClipRecord, EventRecord, Index, IndexHandle, event_momenta};
use recoil::engine::retrieve::{self, Query};
use recoil::engine::{Engine, EngineConfig, Session};
use recoil::labels::{Direction, Exertion, MotionType, Strength, SubsetKey};
use recoil::mocap::{LoadOptions, Scale, bvh};
use recoil::physics::body::BodyModel;
use recoil::physics::momentum::Samples;

const CLIPS: [(&str, MotionType); 4] = [
    ("lafan1/segments/walk1_subject1_walk2.bvh", MotionType::Walk),
    ("lafan1/segments/walk3_subject1_walk2.bvh", MotionType::Walk),
    (
        "lafan1/segments/pushAndStumble1_subject2_run.bvh",
        MotionType::Run,
    ),
    ("lafan1/segments/jumps1_subject5_big.bvh", MotionType::Jump),
];

/// Events every `step` frames, labels cycling through every subset key of the clip's type;
/// `replicate` copies of each event.
fn index(step: usize, replicate: usize) -> Index {
    let dir = recoil::mocap::data_dir().expect("shared mocap (set RECOIL_MOCAP_DIR)");
    let mut clips = Vec::new();
    let mut events = Vec::new();
    let mut k = 0usize;
    for (i, (rel, motion)) in CLIPS.iter().enumerate() {
        let mut clip = bvh::read_file(dir.join(rel)).unwrap();
        clip.apply(&LoadOptions {
            scale: Scale::Fixed(0.01),
            ..Default::default()
        });
        let body = BodyModel::default_for(&clip.skeleton);
        for frame in (30..clip.frames().saturating_sub(60)).step_by(step) {
            let key = SubsetKey {
                motion: *motion,
                exertion: Exertion::ALL[k % 4],
                strength: Strength::ALL[(k / 4) % 3],
                direction: Direction::ALL[(k / 12) % 4],
            };
            k += 1;
            let momenta = event_momenta(&body, &clip, frame);
            for r in 0..replicate {
                events.push(EventRecord {
                    id: events.len() as i64,
                    clip: i,
                    frame,
                    key,
                    force_heading: key.direction.unit_force() * 200.0,
                    impulse: 20.0,
                    labelled: true,
                    group: format!("{rel}@{frame}#{r}"),
                    outcome: None,
                    momenta: momenta.clone(),
                });
            }
        }
        let topology = clip.skeleton.topology_id();
        clips.push(ClipRecord {
            id: i as i64,
            name: rel.to_string(),
            topology,
            motion: *motion,
            clip: Arc::new(clip),
            mass: 70.0,
            height: 1.78,
        });
    }
    Index::build(clips, events)
}

fn sessions(engine: &Engine) -> Vec<Session> {
    let idx = engine.index.load();
    (0..idx.clips.len())
        .filter(|&c| idx.subsets_of(&idx.clips[c].topology).next().is_some())
        .map(|c| {
            let mut s = engine.session(&idx.clips[c].topology, 70.0, 1.78).unwrap();
            let t = (idx.clips[c].clip.duration() * 0.5).min(3.0);
            s.set_playhead(c, t, idx.clips.len()).unwrap();
            s
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    // Only when benchmarking for real (`cargo bench` passes --bench): listing or test mode
    // (nextest, `cargo test --benches`) must stay quiet and quick.
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let from_db = common::database_index();
    let source = if from_db.is_some() {
        "the database of RECOIL_BENCH_DB"
    } else {
        "a synthetic sample-sized index of LAFAN1 captures"
    };
    let engine = Engine::new(
        Arc::new(IndexHandle::new(from_db.unwrap_or_else(|| index(5, 1)))),
        EngineConfig::default(),
    );
    let idx = engine.index.load();
    println!(
        "index: {source}: {} events in {} subsets, {} clips",
        idx.events.len(),
        idx.subsets.len(),
        idx.clips.len()
    );
    let sess = sessions(&engine);
    let weights = recoil::engine::retrieve::joint_weights(
        &sess[0].skeleton.depths(),
        &sess[0]
            .body
            .segments
            .iter()
            .map(|s| s.mass > 0.0)
            .collect::<Vec<_>>(),
        2.5,
    );
    let joints = sess[0].skeleton.len();
    let q_event = (0..idx.events.len())
        .find(|&e| idx.clips[idx.events[e].clip].topology == sess[0].topology)
        .unwrap();
    let query = |e: usize| {
        Query::new(
            &Samples {
                interval: 1.0 / 6.0,
                start: 0.0,
                joints,
                values: idx.events[e].momenta.clone(),
            },
            weights.clone(),
        )
    };
    // Subsets of the first session's skeleton kind (the query's momenta are of that kind).
    let keys: Vec<_> = idx
        .subsets
        .keys()
        .filter(|(t, _)| *t == sess[0].topology)
        .cloned()
        .collect();
    let q0 = query(q_event);
    c.bench_function("retrieve: eq. 8 over the located subset", |b| {
        let mut i = 0;
        b.iter(|| {
            i += 1;
            let (t, k) = &keys[i % keys.len()];
            let (_, s) = retrieve::locate(&idx.subsets, t, *k).unwrap();
            black_box(retrieve::scan(&q0, s, 5, &|_| false))
        })
    });
    common::percentiles("retrieve (locate + scan), sample-sized index", |i| {
        let (t, k) = &keys[i % keys.len()];
        let (_, s) = retrieve::locate(&idx.subsets, t, *k).unwrap();
        black_box(retrieve::scan(&q0, s, 5, &|_| false));
    });
    c.bench_function("react: a whole push (playhead)", |b| {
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
    let mut stage = Histogram::<u64>::new(3).unwrap();
    common::percentiles("react (whole push)", |i| {
        let r = engine
            .react(&sess[i % sess.len()], &common::push(i))
            .unwrap();
        stage
            .record(r.timings.locate_us + r.timings.retrieve_us)
            .unwrap();
        black_box(r);
    });
    println!(
        "react's locate + retrieve stages (engine defaults: pose term, neighbour strengths): p50={} µs p99={} µs",
        stage.value_at_quantile(0.5),
        stage.value_at_quantile(0.99)
    );
    // What the push response (COM steered by the impulse, periodic nominal) costs.
    let mut plain = engine.config.clone();
    plain.response.enabled = false;
    plain.predict.periodic_nominal = false;
    let plain = Engine::new(engine.index.clone(), plain);
    common::percentiles("react (whole push), push response off", |i| {
        black_box(
            plain
                .react(&sess[i % sess.len()], &common::push(i))
                .unwrap(),
        );
    });

    let big = common::replicate(&idx, 100);
    println!(
        "100x index: {} events in {} subsets",
        big.events.len(),
        big.subsets.len()
    );
    common::percentiles("100x: locate + scan of the subset", |i| {
        let (t, k) = &keys[i % keys.len()];
        let (_, s) = retrieve::locate(&big.subsets, t, *k).unwrap();
        black_box(retrieve::scan(&q0, s, 5, &|_| false));
    });
    let topo = keys[0].0.clone();
    let whole = retrieve::whole_database(&big.subsets, &topo, None);
    println!(
        "100x whole-database scan set: {} events",
        whole.events.len()
    );
    common::percentiles("100x: whole-database scan", |_| {
        black_box(retrieve::scan(&q0, &whole, 5, &|_| false));
    });
}

criterion_group! {
    name = benches;
    // criterion's charts draw text: the embedded font first.
    config = { recoil::cli::plot_fonts().expect("the plot font"); Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3)).warm_up_time(std::time::Duration::from_secs(1)) };
    targets = bench
}
criterion_main!(benches);
