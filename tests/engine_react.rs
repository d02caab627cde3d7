//! The engine on real captures: an in-memory index of CMU walks with labelled events, pushed
//! through the whole online stage.

use std::sync::Arc;

use glam::Vec3;
use recoil::engine::index::{ClipRecord, EventRecord, Index, IndexHandle, event_momenta};
use recoil::engine::{Engine, EngineConfig, EngineError, ForceFrame, Perturbation, Pose, Session};
use recoil::labels::{Direction, Exertion, MotionType, Strength, SubsetKey};
use recoil::mocap::kinematics::quat_angle;
use recoil::mocap::{Clip, LoadOptions, Scale, bvh};
use recoil::physics::body::BodyModel;

fn load(rel: &str) -> Clip {
    let dir = recoil::mocap::data_dir().expect("shared mocap (set RECOIL_MOCAP_DIR)");
    let mut c = bvh::read_file(dir.join(rel)).unwrap();
    c.apply(&LoadOptions {
        scale: Scale::Fixed(0.01),
        fps: None,
        skip_frames: 1,
        ..Default::default()
    });
    c
}

fn key(e: Exertion, s: Strength, d: Direction) -> SubsetKey {
    SubsetKey {
        motion: MotionType::Walk,
        exertion: e,
        strength: s,
        direction: d,
    }
}

/// Three walks; events at a few frames, all "walk / back / b / front" but one "waist" event.
fn engine() -> (Engine, String) {
    let names = [
        "cmu/walk/07_01.bvh",
        "cmu/walk/07_02.bvh",
        "cmu/walk/08_01.bvh",
    ];
    let mut clips = Vec::new();
    let mut events = Vec::new();
    for (i, n) in names.iter().enumerate() {
        let clip = load(n);
        let body = BodyModel::default_for(&clip.skeleton);
        for (k, frame) in [40usize, 90, 120].into_iter().enumerate() {
            let exertion = if i == 2 && k == 2 {
                Exertion::Waist
            } else {
                Exertion::Back
            };
            events.push(EventRecord {
                id: (i * 10 + k) as i64,
                clip: i,
                frame,
                key: key(exertion, Strength::B, Direction::Front),
                force_heading: Vec3::new(0.0, 0.0, -200.0),
                impulse: 20.0,
                labelled: true,
                group: format!("{n}@{frame}"),
                outcome: None,
                momenta: event_momenta(&body, &clip, frame),
            });
        }
        clips.push(walk_record(i as i64 + 1, n, clip));
    }
    let topology = clips[0].topology.clone();
    let index = Index::build(clips, events);
    (
        Engine::new(Arc::new(IndexHandle::new(index)), EngineConfig::default()),
        topology,
    )
}

fn back_push(force: Vec3) -> Perturbation {
    Perturbation {
        joint: Exertion::Back,
        force,
        frame: ForceFrame::Heading,
        duration: 0.1,
        intended_path: Vec::new(),
    }
}

/// A CMU walk as a clip record of a test index.
fn walk_record(id: i64, name: &str, clip: Clip) -> ClipRecord {
    ClipRecord {
        id,
        name: name.into(),
        topology: clip.skeleton.topology_id(),
        motion: MotionType::Walk,
        clip: Arc::new(clip),
        mass: 70.0,
        height: 1.78,
    }
}

/// A labelled back push from the front (strength B) at frame 50 of `window`, the index's clip
/// `clip` (also the event's id), simulated on the base capture that `group` names.
fn window_event(clip: usize, window: &Clip, group: &str) -> EventRecord {
    EventRecord {
        id: clip as i64,
        clip,
        frame: 50,
        key: key(Exertion::Back, Strength::B, Direction::Front),
        force_heading: Vec3::new(0.0, 0.0, -200.0),
        impulse: 20.0,
        labelled: true,
        group: group.into(),
        outcome: None,
        momenta: event_momenta(&BodyModel::default_for(&window.skeleton), window, 50),
    }
}

/// Streams `clip`'s frames `frames` into `s` at the clip's own times.
fn stream(s: &mut Session, clip: &Clip, frames: impl Iterator<Item = usize>) {
    for f in frames {
        s.push_pose(Pose {
            time: f as f64 * clip.frame_time as f64,
            root: clip.root_translation[f],
            rotations: clip.frame_rotations(f).to_vec(),
        })
        .unwrap();
    }
}

#[test]
fn playhead_push_retrieves_from_the_subset_and_joins_the_motion() {
    let (engine, topo) = engine();
    let mut s = engine.session(&topo, 70.0, 1.78).unwrap();
    s.set_playhead(0, 1.0, 3).unwrap();
    let r = engine
        .react(&s, &back_push(Vec3::new(0.0, 0.0, -200.0)))
        .unwrap();
    assert_eq!(
        r.retrieval.subset,
        key(Exertion::Back, Strength::B, Direction::Front)
    );
    assert_eq!(r.retrieval.fallback_from, None);
    assert!(
        r.retrieval.score > 0.0 && r.retrieval.score <= 1.0 + 1e-4,
        "{}",
        r.retrieval.score
    );
    assert!(
        r.predicted.len() as f32 * r.frame_time >= 1.5,
        "{} predicted frames",
        r.predicted.len()
    );
    assert!(r.continuation.len() as f32 * r.frame_time >= 1.9);
    // The continuation starts where the character is.
    let clip = &engine.index.load().clips[0].clip;
    let p = (1.0 / clip.frame_time).round() as usize;
    let first = &r.continuation[0];
    assert!(
        (first.root - clip.root_translation[p]).length() < 0.01,
        "root jumps by {:?}",
        first.root - clip.root_translation[p]
    );
    for (j, q) in first.rotations.iter().enumerate() {
        let a = quat_angle(*q, clip.frame_rotations(p)[j]);
        assert!(a < 0.02, "joint {j} jumps by {a} rad");
    }
    assert!(
        r.continuation
            .iter()
            .all(|p| p.root.is_finite() && p.rotations.iter().all(|q| q.is_finite()))
    );
}

#[test]
fn an_empty_subset_falls_back_and_says_so() {
    let (engine, topo) = engine();
    let mut s = engine.session(&topo, 70.0, 1.78).unwrap();
    s.set_playhead(1, 0.8, 3).unwrap();
    // From the left: no such events; the nearest subset is the same joint and strength.
    let r = engine
        .react(&s, &back_push(Vec3::new(-200.0, 0.0, 0.0)))
        .unwrap();
    assert_eq!(
        r.retrieval.fallback_from,
        Some(key(Exertion::Back, Strength::B, Direction::Left))
    );
    assert_eq!(r.retrieval.subset.exertion, Exertion::Back);
}

#[test]
fn streamed_poses_work_like_a_playhead() {
    let (engine, topo) = engine();
    let clip = engine.index.load().clips[1].clip.clone();
    let mut s = engine.session(&topo, 70.0, 1.78).unwrap();
    stream(&mut s, &clip, 0..60);
    let r = engine
        .react(&s, &back_push(Vec3::new(0.0, 0.0, -200.0)))
        .unwrap();
    let last = s.current().unwrap();
    assert!((r.continuation[0].root - last.root).length() < 0.01);
    assert_eq!(r.retrieval.subset.motion, MotionType::Walk);
}

/// Once the history is full, each pose it lets go hands its storage to the next: a stream decoded
/// into `take_rotation_buffer` reuses the same allocations and keeps a bounded history.
#[test]
fn a_full_history_lends_the_storage_of_the_pose_it_lets_go() {
    let (engine, topo) = engine();
    let mut s = engine.session(&topo, 70.0, 1.78).unwrap();
    let n = s.skeleton.len();
    let mut lent = std::collections::HashSet::new();
    for k in 0..300 {
        let mut rotations = s.take_rotation_buffer();
        assert!(rotations.is_empty());
        if rotations.capacity() > 0 {
            lent.insert(rotations.as_ptr() as usize);
        }
        rotations.extend(std::iter::repeat_n(glam::Quat::IDENTITY, n));
        let time = k as f64 / 30.0;
        s.push_pose(Pose {
            time,
            root: Vec3::new(time as f32, 0.9, 0.0),
            rotations,
        })
        .unwrap();
    }
    // 2 s of history at 30 Hz holds 61 poses; every later pose came in storage let go before.
    assert!(s.history.len() <= 62, "{}", s.history.len());
    assert!(lent.len() <= 63, "{} distinct buffers lent", lent.len());
    assert!(lent.len() >= 50, "{} distinct buffers lent", lent.len());
    assert_eq!(s.current().unwrap().rotations.len(), n);
}

#[test]
fn bad_requests_are_invalid_input_with_a_reason() {
    let (engine, topo) = engine();
    let mut s = engine.session(&topo, 70.0, 1.78).unwrap();
    let n = s.skeleton.len();
    let pose = |t: f64| Pose {
        time: t,
        root: Vec3::ZERO,
        rotations: vec![glam::Quat::IDENTITY; n],
    };
    s.push_pose(pose(1.0)).unwrap();
    let cases = [
        (s.push_pose(pose(0.5)), "not after"),
        (
            s.push_pose(Pose {
                rotations: vec![glam::Quat::IDENTITY; 3],
                ..pose(2.0)
            }),
            "rotations",
        ),
        (
            s.push_pose(Pose {
                root: Vec3::NAN,
                ..pose(2.0)
            }),
            "root",
        ),
        (
            s.push_pose(Pose {
                rotations: vec![glam::Quat::from_xyzw(0.0, 0.0, 0.0, 2.0); n],
                ..pose(2.0)
            }),
            "unit",
        ),
    ];
    for (res, want) in cases {
        match res {
            Err(EngineError::InvalidInput(m)) => assert!(m.contains(want), "{m:?} lacks {want:?}"),
            other => panic!("expected InvalidInput({want}), got {other:?}"),
        }
    }
    for (push, want) in [
        (back_push(Vec3::NAN), "finite"),
        (back_push(Vec3::new(0.0, 0.0, 1e6)), "exceeds"),
        (back_push(Vec3::ZERO), "zero"),
    ] {
        match engine.react(&s, &push) {
            Err(EngineError::InvalidInput(m)) => assert!(m.contains(want), "{m:?} lacks {want:?}"),
            other => panic!("expected InvalidInput({want}), got {other:?}"),
        }
    }
    assert!(matches!(
        engine.session("nope", 70.0, 1.78),
        Err(EngineError::NoData(_))
    ));
    assert!(matches!(
        engine.session(&topo, f32::NAN, 1.78),
        Err(EngineError::InvalidInput(_))
    ));
}

#[test]
fn an_event_matches_itself_best() {
    let (engine, topo) = engine();
    let index = engine.index.load();
    let subset = &index.subsets[&(
        topo.clone(),
        key(Exertion::Back, Strength::B, Direction::Front),
    )];
    let s = engine.session(&topo, 70.0, 1.78).unwrap();
    let massive: Vec<bool> = s.body.segments.iter().map(|x| x.mass > 0.0).collect();
    let w = recoil::engine::retrieve::joint_weights(&s.skeleton.depths(), &massive, 2.5);
    let ev = &index.events[subset.events[3]];
    let q = recoil::engine::retrieve::Query::new(
        &recoil::physics::momentum::Samples {
            interval: 1.0 / 6.0,
            start: 0.0,
            joints: s.skeleton.len(),
            values: ev.momenta.clone(),
        },
        w,
    );
    let top = recoil::engine::retrieve::scan(&q, subset, 3, &|_| false);
    assert_eq!(top[0].event, subset.events[3]);
    assert!((top[0].score - 1.0).abs() < 1e-3, "{}", top[0].score);
    assert!(top[1].score < top[0].score);
}

#[test]
fn evaluation_covers_every_method_and_writes_a_table() {
    use recoil::engine::eval::{EvalOptions, Method, evaluate, to_markdown};
    let (engine, _) = engine();
    let report = evaluate(
        &engine,
        &EvalOptions {
            window: 0.5,
            history: 0.3,
            min_history: 0.2,
            ..Default::default()
        },
    );
    assert!(report.queries >= 3, "{} queries", report.queries);
    for m in Method::ALL {
        let n = report.outcomes.iter().filter(|o| o.method == m).count();
        assert_eq!(
            n, report.queries,
            "{m:?} answered {n} of {}",
            report.queries
        );
    }
    // Every figure is a real measurement, and the subset search keeps to the asked-for joint
    // (every event but one is a back push, and leave-one-out leaves others to choose from).
    for o in &report.outcomes {
        assert!(o.mpjpe_cm.is_finite() && o.mpjpe_cm >= 0.0, "{o:?}");
    }
    let ours: Vec<_> = report
        .outcomes
        .iter()
        .filter(|o| o.method == Method::Ours)
        .collect();
    let same_joint = ours.iter().filter(|o| o.same_labels[0]).count();
    assert!(
        same_joint * 3 >= ours.len() * 2,
        "{same_joint} of {}",
        ours.len()
    );
    assert!(recoil::engine::eval::mean_mpjpe(&report, Method::Ours).is_finite());
    let md = to_markdown(&report, "three CMU walks");
    assert!(md.contains("| method |") && md.contains("three CMU walks"));
    // One row per method in the first table (the per-kind table follows it).
    assert_eq!(
        md.lines()
            .skip_while(|l| !l.starts_with("| method"))
            .skip(2)
            .take_while(|l| l.starts_with("| "))
            .count(),
        Method::ALL.len()
    );
    assert!(md.contains("| kind (a clip of it) |"), "{md}");
}

#[test]
fn layering_adds_only_the_reaction_to_the_characters_motion() {
    use glam::Quat;
    use recoil::engine::blend::{Gain, layer};
    let twin = load("cmu/walk/07_01.bvh").slice(0, 120);
    let nominal = load("cmu/walk/07_02.bvh").slice(0, 120);
    let j = twin.joints();
    // The "pushed" clip: the twin plus a growing lean of joint 3 and a root drift to +X.
    let mut pushed = twin.clone();
    for f in 0..pushed.frames() {
        let s = f as f32 / 119.0;
        pushed.root_translation[f] += Vec3::new(0.2 * s, 0.0, 0.0);
        let q = &mut pushed.rotations[f * j + 3];
        *q = (Quat::from_rotation_z(0.5 * s) * *q).normalize();
    }
    let turn = Quat::from_rotation_y(std::f32::consts::FRAC_PI_2);
    // No reaction: the character's motion comes back unchanged.
    let same = layer(&nominal, (&twin, &twin), turn, 1.0, Gain::uniform(1.0));
    for f in 0..nominal.frames() {
        assert!((same.root_translation[f] - nominal.root_translation[f]).length() < 1e-5);
        for k in 0..j {
            assert!(quat_angle(same.rotations[f * j + k], nominal.rotations[f * j + k]) < 1e-3);
        }
    }
    // The reaction: starts on the character's pose, the lean lands on joint 3 only, the drift is
    // turned into the character's heading (+X → −Z for a quarter turn) and scaled.
    let out = layer(&nominal, (&pushed, &twin), turn, 0.5, Gain::uniform(1.0));
    assert!((out.root_translation[0] - nominal.root_translation[0]).length() < 1e-5);
    let drift = out.root_translation[119] - nominal.root_translation[119];
    assert!(
        (drift - Vec3::new(0.0, 0.0, -0.1)).length() < 1e-4,
        "{drift}"
    );
    let lean = quat_angle(out.rotations[119 * j + 3], nominal.rotations[119 * j + 3]);
    assert!((lean - 0.5).abs() < 1e-3, "{lean}");
    assert!(quat_angle(out.rotations[119 * j + 4], nominal.rotations[119 * j + 4]) < 1e-3);
}

#[test]
fn a_simulated_window_finds_its_base_capture_as_twin() {
    let base = load("cmu/walk/07_01.bvh");
    let window = base.slice(20, 200);
    let index = Index::build(
        vec![
            walk_record(1, "07_01", base.clone()),
            walk_record(2, "07_01_f70_back_b_front", window.clone()),
            walk_record(3, "07_02_f70_back_b_front", window.clone()),
        ],
        vec![
            window_event(1, &window, "07_01@0.417"),
            // Its base is not in the index: no twin.
            window_event(2, &window, "07_02@0.417"),
        ],
    );
    assert_eq!(index.twins, vec![Some((0, 70)), None]);
}

#[test]
fn sampled_momenta_equal_the_whole_clip_resampled() {
    // A 31-joint CMU skeleton and the 43-joint one with fingers and eyes (which carry no mass,
    // so the samples pose only part of it).
    for path in ["cmu/walk/07_01.bvh", "cmu/jump/13_11.bvh"] {
        sampled_momenta_match(&load(path));
    }
}

fn sampled_momenta_match(clip: &Clip) {
    use recoil::physics::momentum::{SAMPLE_INTERVAL, clip_momenta, resample, sampled_momenta};
    let body = BodyModel::default_for(&clip.skeleton);
    let (_, local, _) = clip_momenta(&body, clip);
    let j = clip.joints();
    let end = clip.duration();
    // From the first frame, mid-clip between frames, and running off the end (fewer samples).
    for start in [0.0, 0.731, end - 0.9] {
        let want = resample(&local, j, clip.frame_time, start, SAMPLE_INTERVAL, 10);
        let got = sampled_momenta(&body, clip, start, SAMPLE_INTERVAL, 10);
        assert_eq!(got.len(), want.len(), "start {start}");
        assert!(want.values.iter().any(|v| v.length() > 0.1));
        for (a, b) in got.values.iter().zip(&want.values) {
            assert!(
                (*a - *b).length() <= 1e-4 * (1.0 + b.length()),
                "{a} vs {b}"
            );
        }
    }
}

#[test]
fn streamed_poses_layer_onto_captured_futures_only() {
    // A base capture with no event (so the motion library holds it) and a window of it with a
    // labelled push whose twin is the base: a reaction that can be layered.
    let base = load("cmu/walk/07_01.bvh");
    let window = base.slice(20, 200);
    let topology = base.skeleton.topology_id();
    let event = window_event(1, &window, "07_01@0.417");
    let index = Index::build(
        vec![
            walk_record(1, "07_01", base.clone()),
            walk_record(2, "07_01_f70_back_b_front", window),
        ],
        vec![event],
    );
    assert!(index.twins[0].is_some());
    let handle = Arc::new(IndexHandle::new(index));
    // Streams `seconds` of the base capture up to 2.2 s in, then pushes.
    let layered = |seconds: f32, periodic: bool, library: bool| {
        let mut config = EngineConfig::default();
        config.predict.periodic_nominal = periodic;
        config.predict.library_nominal = library;
        let engine = Engine::new(handle.clone(), config);
        let mut s = engine.session(&topology, 70.0, 1.78).unwrap();
        let dt = base.frame_time;
        let end = (2.2 / dt) as usize;
        stream(&mut s, &base, end - (seconds / dt) as usize..=end);
        let r = engine
            .react(&s, &back_push(Vec3::new(0.0, 0.0, -200.0)))
            .unwrap();
        assert_eq!(r.retrieval.event_id, 1);
        r.retrieval.layered
    };
    // Two seconds of a steady walk hold a cycle: the future is the character's own cycle
    // repeated, and the reaction is layered onto it.
    assert!(
        layered(2.0, true, false),
        "not layered onto the repeated cycle"
    );
    // Under a cycle of history: the library's match.
    assert!(
        layered(0.6, true, true),
        "not layered onto the library's match"
    );
    // Neither: constant velocities, a guess too poor to layer onto.
    assert!(
        !layered(0.6, true, false),
        "layered onto constant velocities"
    );
    assert!(
        !layered(2.0, false, false),
        "layered onto constant velocities"
    );
}

#[test]
fn the_balance_term_retrieves_the_reaction_to_a_push_of_the_same_size() {
    // Two events of one subset (walk / back / b / front) that differ only in their push's
    // size within the level: the same clip, frame and momenta, so eq. 8 and the pose term tie.
    let clip = load("cmu/walk/07_01.bvh");
    let body = BodyModel::default_for(&clip.skeleton);
    let event = |id: i64, impulse: f32| EventRecord {
        id,
        clip: 0,
        frame: 90,
        key: key(Exertion::Back, Strength::B, Direction::Front),
        force_heading: Vec3::new(0.0, 0.0, -10.0 * impulse),
        impulse,
        labelled: true,
        group: format!("07_01@{id}"),
        outcome: None,
        momenta: event_momenta(&body, &clip, 90),
    };
    let events = vec![event(1, 27.0), event(2, 15.0)];
    let clips = vec![
        walk_record(1, "cmu/walk/07_01.bvh", clip),
        walk_record(2, "cmu/walk/07_02.bvh", load("cmu/walk/07_02.bvh")),
    ];
    let topo = clips[0].topology.clone();
    let index = Arc::new(IndexHandle::new(Index::build(clips, events)));
    let retrieved = |balance_weight: f32, impulse: f32| {
        let mut config = EngineConfig::default();
        config.retrieval.balance_weight = balance_weight;
        let engine = Engine::new(index.clone(), config);
        let mut s = engine.session(&topo, 70.0, 1.78).unwrap();
        s.set_playhead(1, 1.0, 3).unwrap();
        let r = engine
            .react(&s, &back_push(Vec3::new(0.0, 0.0, -10.0 * impulse)))
            .unwrap();
        assert_eq!(
            r.retrieval.subset,
            key(Exertion::Back, Strength::B, Direction::Front)
        );
        r.retrieval.event_id
    };
    // With the term, each push gets the event of its own size.
    assert_eq!((retrieved(40.0, 15.0), retrieved(40.0, 27.0)), (2, 1));
    // Without it the two tie, and the first event wins both.
    assert_eq!((retrieved(0.0, 15.0), retrieved(0.0, 27.0)), (1, 1));
}

/// What the server does under load (`limits.brownout_in_flight`): a push asked for the nearest
/// capture alone (`Options::library_consensus`) is answered exactly as by an engine configured
/// that way, and the default (the capture three agree on) answers some pushes otherwise.
#[test]
fn the_cheaper_match_under_load_is_the_nearest_capture_alone() {
    let (with_events, topology) = engine();
    // The three walks with events, and five more without: the motion library's captures.
    let mut clips: Vec<ClipRecord> = with_events.index.load().clips.to_vec();
    let events = with_events.index.load().events.to_vec();
    for (k, n) in [
        "cmu/walk/07_03.bvh",
        "cmu/walk/07_06.bvh",
        "cmu/walk/08_02.bvh",
        "cmu/walk/08_03.bvh",
        "cmu/walk/12_01.bvh",
    ]
    .iter()
    .enumerate()
    {
        clips.push(walk_record(10 + k as i64, n, load(n)));
    }
    let query = load("cmu/walk/02_01.bvh");
    let handle = Arc::new(IndexHandle::new(Index::build(clips, events)));
    let default = Engine::new(handle.clone(), EngineConfig::default());
    assert_eq!(default.config.predict.library_consensus, 3);
    let mut config = EngineConfig::default();
    config.predict.library_consensus = 1;
    let nearest = Engine::new(handle, config);
    let cheap = recoil::engine::react::Options {
        library_consensus: Some(1),
        ..Default::default()
    };
    let push = back_push(Vec3::new(0.0, 0.0, -200.0));
    let dt = query.frame_time;
    let history = (0.6 / dt) as usize;
    let mut differ = 0;
    let ends: Vec<usize> = (history..query.frames() - 1)
        .step_by((0.3 / dt) as usize)
        .collect();
    for &end in &ends {
        let mut s = default.session(&topology, 70.0, 1.78).unwrap();
        stream(&mut s, &query, end - history..=end);
        let asked = recoil::engine::react::react(&default, &s, &push, &cheap).unwrap();
        let configured = nearest.react(&s, &push).unwrap();
        assert_eq!(
            asked.continuation, configured.continuation,
            "push at frame {end}"
        );
        assert_eq!(asked.predicted, configured.predicted, "push at frame {end}");
        let agreed = default.react(&s, &push).unwrap();
        differ += usize::from(agreed.continuation != configured.continuation);
    }
    eprintln!(
        "{differ} of {} pushes matched another capture by default",
        ends.len()
    );
    assert!(
        differ > 0,
        "the default matched the nearest capture on all {} pushes",
        ends.len()
    );
}
