//! Retrieval pooled over skeleton kinds: a CMU walk (Daz naming) and a LAFAN1 walk in one
//! index, each kind with events of its own subset only, pushed through the whole online stage.
//! And a motion type the session's kind holds no pushes of, looked for in the other kind's
//! (`engine.retrieval.pool_missing_motion`).

use std::sync::Arc;

use glam::Vec3;
use recoil::engine::index::{ClipRecord, EventRecord, Index, IndexHandle, event_momenta};
use recoil::engine::{Engine, EngineConfig, ForceFrame, Perturbation, Pose, RetrievalConfig};
use recoil::labels::{Direction, Exertion, MotionType, Strength, SubsetKey};
use recoil::mocap::{Clip, LoadOptions, Scale, bvh};
use recoil::physics::body::BodyModel;

fn load(rel: &str, opts: LoadOptions) -> Clip {
    let dir = recoil::mocap::data_dir().expect("shared mocap (set RECOIL_MOCAP_DIR)");
    let mut c = bvh::read_file(dir.join(rel)).unwrap();
    c.apply(&opts);
    c
}

fn key(e: Exertion) -> SubsetKey {
    key_of(MotionType::Walk, e)
}

fn key_of(motion: MotionType, e: Exertion) -> SubsetKey {
    SubsetKey {
        motion,
        exertion: e,
        strength: Strength::B,
        direction: Direction::Back,
    }
}

/// CMU 07_01 with "back" events, LAFAN1 walk1 with "waist" events: pushed at the back, a LAFAN1
/// session finds its own kind's subset empty.
fn engine(pool: bool) -> (Engine, Clip, String, String) {
    engine_with(
        MotionType::Walk,
        RetrievalConfig {
            pool_kinds: pool,
            ..Default::default()
        },
    )
}

/// [`engine`] with the CMU kind's events labelled `cmu_motion`, and `retrieval`.
fn engine_with(
    cmu_motion: MotionType,
    retrieval: RetrievalConfig,
) -> (Engine, Clip, String, String) {
    let cmu = load(
        "cmu/walk/07_01.bvh",
        LoadOptions {
            scale: Scale::Fixed(0.01),
            skip_frames: 1,
            ..Default::default()
        },
    );
    let lafan = load(
        "lafan1/segments/walk1_subject1_walk2.bvh",
        LoadOptions::default(),
    );
    let mut clips = Vec::new();
    let mut events = Vec::new();
    for (i, (name, clip, key)) in [
        ("cmu/walk/07_01", cmu, key_of(cmu_motion, Exertion::Back)),
        (
            "lafan1/walk1_subject1_walk2",
            lafan.clone(),
            key(Exertion::Waist),
        ),
    ]
    .into_iter()
    .enumerate()
    {
        let body = BodyModel::default_for(&clip.skeleton);
        let frames = [40usize, 90, 140];
        for (k, frame) in frames.into_iter().enumerate() {
            events.push(EventRecord {
                id: (i * 10 + k) as i64,
                clip: i,
                frame,
                key,
                force_heading: Vec3::new(0.0, 0.0, 200.0),
                impulse: 20.0,
                labelled: true,
                group: format!("{name}@{frame}"),
                outcome: None,
                momenta: event_momenta(&body, &clip, frame),
            });
        }
        clips.push(ClipRecord {
            id: i as i64 + 1,
            name: name.to_string(),
            topology: clip.skeleton.topology_id(),
            motion: MotionType::Walk,
            clip: Arc::new(clip),
            mass: 70.0,
            height: 1.78,
        });
    }
    let (cmu_kind, lafan_kind) = (clips[0].topology.clone(), clips[1].topology.clone());
    assert_ne!(cmu_kind, lafan_kind);
    let index = Index::build(clips, events);
    let config = EngineConfig {
        retrieval,
        ..Default::default()
    };
    (
        Engine::new(Arc::new(IndexHandle::new(index)), config),
        lafan,
        cmu_kind,
        lafan_kind,
    )
}

#[test]
fn pooled_subsets_hold_every_kind_and_leave_the_own_kind_as_it_was() {
    let (engine, _, cmu, lafan) = engine(true);
    let index = engine.index.load();
    let pooled = &index.pooled().subsets;
    // The share of a subset's momenta that move (its lanes' "still" flag is 0).
    let moving = |s: &recoil::engine::index::Subset| {
        let n = s.events.len() * s.stride();
        (0..n)
            .filter(|&k| !s.still(k / s.stride(), k % s.stride()))
            .count() as f32
            / n as f32
    };
    for kind in [&cmu, &lafan] {
        let joints = index.skeletons[kind].len();
        // The share of this kind's own momenta that move (massless joints never do).
        let own_share = index
            .subsets_of(kind)
            .map(|(_, s)| moving(s))
            .next()
            .unwrap();
        for e in [Exertion::Back, Exertion::Waist] {
            let s = &pooled[&(kind.clone(), key(e))];
            assert_eq!(s.joints, joints);
            assert_eq!(s.events.len(), 3, "{kind} {e}");
            assert_eq!(s.lanes.len(), 3 * s.stride() * recoil::engine::index::LANES);
            // The kind's own events carry exactly the data of its own subsets.
            if let Some(own) = index.subsets.get(&(kind.clone(), key(e))) {
                assert_eq!(own.events, s.events);
                assert_eq!(own.lanes, s.lanes);
            } else {
                // Another kind's momenta, remapped: about as many of this kind's joints move
                // as in its own data.
                let share = moving(s);
                assert!(
                    share > 0.8 * own_share,
                    "{share} of the remapped momenta move, {own_share} of the kind's own"
                );
            }
        }
    }
    // Mappings both ways between the two kinds.
    let there = index.pooled_retarget(&lafan, &cmu).expect("lafan → cmu");
    assert!(there.coverage > 0.8, "coverage {}", there.coverage);
    assert!(index.pooled_retarget(&cmu, &lafan).is_some());
    assert!(index.pooled_retarget(&cmu, &cmu).is_none());
}

/// A LAFAN1 session streaming its walk, pushed at the back.
fn push_lafan(engine: &Engine, lafan: &Clip, kind: &str) -> (recoil::engine::Reaction, Pose) {
    push_lafan_as(engine, lafan, kind, None)
}

/// [`push_lafan`], its motion type taken as `motion` when given instead of classified.
fn push_lafan_as(
    engine: &Engine,
    lafan: &Clip,
    kind: &str,
    motion: Option<MotionType>,
) -> (recoil::engine::Reaction, Pose) {
    let mut s = engine.session(kind, 70.0, 1.78).unwrap();
    let dt = lafan.frame_time as f64;
    let mut last = None;
    for f in 200..260 {
        let p = Pose {
            time: f as f64 * dt,
            root: lafan.root_translation[f],
            rotations: lafan.frame_rotations(f).to_vec(),
        };
        s.push_pose(p.clone()).unwrap();
        last = Some(p);
    }
    let push = Perturbation {
        joint: Exertion::Back,
        force: Vec3::new(0.0, 0.0, 200.0),
        frame: ForceFrame::Heading,
        duration: 0.1,
        intended_path: Vec::new(),
    };
    let opts = recoil::engine::react::Options {
        motion,
        ..Default::default()
    };
    (
        recoil::engine::react::react(engine, &s, &push, &opts).unwrap(),
        last.unwrap(),
    )
}

#[test]
fn a_pooled_session_retrieves_another_kinds_reaction_on_its_own_skeleton() {
    // Without pooling the LAFAN1 session falls back to its own kind's waist events.
    let (own, lafan, _, lafan_kind) = engine(false);
    let (r, _) = push_lafan(&own, &lafan, &lafan_kind);
    assert_eq!(r.retrieval.fallback_from, Some(key(Exertion::Back)));
    assert!(r.retrieval.clip_name.starts_with("lafan1"));

    // Pooled, the exact subset exists in the CMU kind, and its reaction is carried over.
    let (pooled, lafan, _, lafan_kind) = engine(true);
    let (r, last) = push_lafan(&pooled, &lafan, &lafan_kind);
    assert_eq!(r.retrieval.fallback_from, None, "{:?}", r.retrieval);
    assert_eq!(r.retrieval.subset, key(Exertion::Back));
    assert!(
        r.retrieval.clip_name.starts_with("cmu"),
        "{}",
        r.retrieval.clip_name
    );
    assert!(
        (-1.0..=1.0).contains(&r.retrieval.score),
        "{}",
        r.retrieval.score
    );
    let joints = lafan.skeleton.len();
    assert!(!r.continuation.is_empty());
    for p in &r.continuation {
        assert_eq!(p.rotations.len(), joints);
        assert!(p.root.is_finite());
        assert!(
            p.rotations
                .iter()
                .all(|q| q.is_finite() && recoil::engine::is_unit(*q))
        );
    }
    // The continuation starts from the character's own last pose, on its own skeleton.
    let first = &r.continuation[0];
    assert!(
        (first.root - last.root).length() < 0.02,
        "first root {:?} vs last {:?}",
        first.root,
        last.root
    );
    let skel = &lafan.skeleton;
    let pos = |p: &Pose| {
        let c = Clip {
            skeleton: skel.clone(),
            frame_time: lafan.frame_time,
            root_translation: vec![p.root],
            rotations: p.rotations.clone(),
            translations: None,
        };
        recoil::mocap::kinematics::frame_pose(&c, 0).0
    };
    let (a, b) = (pos(first), pos(&last));
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (*x - *y).length())
        .fold(0.0f32, f32::max);
    assert!(
        worst < 0.05,
        "first frame is {worst} m from the last streamed pose"
    );
}

#[test]
fn a_motion_the_kind_holds_no_pushes_of_is_retrieved_from_another_kinds() {
    // The CMU kind's pushes are jumps; the LAFAN1 kind has walks only. A LAFAN1 character taken
    // as jumping gets the CMU jump, carried onto its skeleton.
    let (engine, lafan, _, kind) = engine_with(MotionType::Jump, RetrievalConfig::default());
    assert!(engine.config.retrieval.pool_missing_motion, "the default");
    assert!(!engine.config.retrieval.pool_kinds);
    let (r, _) = push_lafan_as(&engine, &lafan, &kind, Some(MotionType::Jump));
    assert_eq!(r.retrieval.subset, key_of(MotionType::Jump, Exertion::Back));
    assert!(
        r.retrieval.clip_name.starts_with("cmu"),
        "{:?}",
        r.retrieval
    );
    assert!(!r.continuation.is_empty());
    assert!(
        r.continuation
            .iter()
            .all(|p| p.rotations.len() == lafan.skeleton.len())
    );
    // Walking, it keeps its own kind's walks: the other kind is not searched.
    let (r, _) = push_lafan_as(&engine, &lafan, &kind, Some(MotionType::Walk));
    assert!(
        r.retrieval.clip_name.starts_with("lafan1"),
        "{:?}",
        r.retrieval
    );
    assert_eq!(r.retrieval.subset.motion, MotionType::Walk);
    // Without it, the jump falls back to the kind's own walks.
    let (engine, lafan, _, kind) = engine_with(
        MotionType::Jump,
        RetrievalConfig {
            pool_missing_motion: false,
            ..Default::default()
        },
    );
    let (r, _) = push_lafan_as(&engine, &lafan, &kind, Some(MotionType::Jump));
    assert_eq!(r.retrieval.subset.motion, MotionType::Walk);
    assert_eq!(
        r.retrieval.fallback_from,
        Some(key_of(MotionType::Jump, Exertion::Back))
    );
    assert!(
        r.retrieval.clip_name.starts_with("lafan1"),
        "{:?}",
        r.retrieval
    );
}
