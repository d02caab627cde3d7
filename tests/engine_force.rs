//! Reactions go with the force, on real captures held out of the database.
//!
//! The database: LAFAN1 walks and runs (one skeleton kind) with a real simulated labelled set
//! (`recoil simulate-pushes` on those clips), ingested into a temporary SQLite file and loaded
//! back. One walk and one run are held out of it: no simulation is made from them and none of
//! their events can be retrieved; they are stored only so a client can play them. Each is pushed
//! from the front, back, left and right at strengths A, B and C, at times spread over the clip:
//! - **played** (a playhead on the clip, so the character's nominal future is the capture's own):
//!   the continuation's centre of mass (COM) is compared with the capture's after the push;
//! - **streamed** (2 s of poses at 30 fps, the engine guesses the future from them): the actor's
//!   own turns and stops in the next 0.5 s are unknowable from the past (the guess is off by
//!   decimetres on these LAFAN1 takes), so the push is compared with the same push reversed on
//!   the same stream: half the difference of the two continuations is what the force did;
//! - **streamed with the intended path** (the same stream, each push carrying the capture's own
//!   root path after it, as a game's locomotion controller knows where its character goes):
//!   compared with the capture's future, as when played.
//!
//! All in the world frame the poses came in; the test reads the character's facing from its own
//! hips. Figures are printed (`--nocapture`) beside the assertions.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::Vec3;
use recoil::engine::nominal::PathPoint;
use recoil::engine::{Engine, EngineConfig, ForceFrame, IndexHandle, Perturbation, Pose, Session};
use recoil::labels::{Direction, Exertion, MotionType, Strength};
use recoil::mocap::manifest::{ClipEntry, Manifest};
use recoil::mocap::{Clip, kinematics};
use recoil::store::ingest::{IngestOptions, NoProgress, ingest, manifest_files};

/// Held out of the database and of the simulation: streamed and pushed.
const HELD_OUT: [(&str, MotionType); 2] = [
    ("lafan1/segments/walk2_subject1_walk.bvh", MotionType::Walk),
    ("lafan1/segments/run2_subject4_run2.bvh", MotionType::Run),
];

/// The database's captures (LAFAN1, the held-out clips' skeleton kind).
const BASES: [(&str, MotionType); 6] = [
    ("lafan1/segments/walk1_subject1_walk2.bvh", MotionType::Walk),
    ("lafan1/segments/walk3_subject1_walk2.bvh", MotionType::Walk),
    (
        "lafan1/segments/obstacles2_subject2_run.bvh",
        MotionType::Run,
    ),
    (
        "lafan1/segments/pushAndStumble1_subject2_jog.bvh",
        MotionType::Run,
    ),
    (
        "lafan1/segments/pushAndStumble1_subject3_jog.bvh",
        MotionType::Run,
    ),
    (
        "lafan1/segments/multipleActions1_subject1_run2.bvh",
        MotionType::Run,
    ),
];

/// Seconds of poses streamed before each push.
const HISTORY: f32 = 2.0;
/// Push duration (s).
const DURATION: f32 = 0.1;

fn mocap() -> PathBuf {
    let d = recoil::mocap::data_dir().expect("shared mocap folder (set RECOIL_MOCAP_DIR)");
    std::fs::canonicalize(d).unwrap()
}

fn manifest(root: &Path, clips: &[(&str, MotionType)]) -> Manifest {
    Manifest {
        root: Some(root.to_path_buf()),
        clips: clips
            .iter()
            .map(|(p, m)| ClipEntry {
                path: p.into(),
                motion: Some(*m),
                skip_frames: Some(0),
                scale: Some(0.01),
                ..Default::default()
            })
            .collect(),
        ..Default::default()
    }
}

/// The database: the base captures plus `recoil simulate-pushes` on them (48 pushes spread
/// over the sample plan), and the held-out clips, through SQLite; events on the held-out clips
/// (the detector's) are dropped from the index.
async fn database(tmp: &Path) -> recoil::engine::Index {
    let root = mocap();
    let bases = manifest(&root, &BASES);
    let bases_file = tmp.join("bases.toml");
    std::fs::write(&bases_file, bases.to_toml()).unwrap();
    let sim = tmp.join("sim");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_recoil"))
        .args(["simulate-pushes", "--input"])
        .arg(&root)
        .arg("--out")
        .arg(&sim)
        .arg("--manifest")
        .arg(&bases_file)
        .args(["--preset", "sample", "--seed", "3", "--limit", "48"])
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(status.success(), "simulate-pushes failed");
    let pool = recoil::store::open(&tmp.join("force.db")).await.unwrap();
    let simulated = Manifest::load(&sim.join("manifest.toml")).unwrap();
    for m in [bases, simulated, manifest(&root, &HELD_OUT)] {
        let files = manifest_files(&m);
        let opts = IngestOptions {
            manifest: Some(m),
            ..Default::default()
        };
        let report = ingest(&pool, &files, &opts, Arc::new(NoProgress))
            .await
            .unwrap();
        assert!(report.failed.is_empty(), "{:?}", report.failed);
    }
    let index = recoil::store::load::load_index(&pool).await.unwrap();
    pool.close().await;
    let held: Vec<bool> = index
        .clips
        .iter()
        .map(|c| HELD_OUT.iter().any(|(rel, _)| stem(rel) == c.name))
        .collect();
    assert_eq!(
        held.iter().filter(|h| **h).count(),
        2,
        "both held-out clips stored"
    );
    let events = index.events.into_iter().filter(|e| !held[e.clip]).collect();
    recoil::engine::Index::build(index.clips, events)
}

fn stem(rel: &str) -> &str {
    Path::new(rel).file_stem().unwrap().to_str().unwrap()
}

/// How the held-out clip reaches the engine.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Mode {
    Played,
    Streamed,
    /// Streamed, each push carrying the capture's own root path after it (what a game's
    /// locomotion controller knows of where its character is going).
    StreamedWithPath,
}

/// One push on a held-out clip and what the continuation did.
#[derive(Debug)]
struct Case {
    motion: MotionType,
    mode: Mode,
    spec: Spec,
    /// What the force did to the COM after 0.5 s (m), along it and across it: against the
    /// capture's own future when played, half the difference from the reversed push when
    /// streamed.
    along: f32,
    across: f32,
    /// The relative COM velocity along the force 0.2 s after the push (m/s), over J/m.
    dv_ratio: f32,
    /// Streamed: the COM after 0.5 s against the capture's future (m, along the force).
    along_capture: f32,
    /// Eq. 8 similarity and extra cost of the retrieved events and runner-ups.
    scores: Vec<(f32, f32)>,
    /// The character's facing (from its hips) against its direction of travel (cosine).
    facing_vs_travel: f32,
}

/// The character's forward direction at a frame, from its own hips (the heading convention:
/// facing is perpendicular to right→left hip), and its left (up × forward).
fn forward_left(clip: &Clip, f: usize) -> (Vec3, Vec3) {
    let joint = |name: &str| clip.skeleton.index_of(name).expect("a LAFAN1 hip joint");
    let pos = kinematics::frame_positions(clip, f);
    let across = pos[joint("LeftUpLeg")] - pos[joint("RightUpLeg")];
    let fwd = across.cross(Vec3::Y).with_y(0.0).normalize();
    (fwd, Vec3::Y.cross(fwd))
}

/// Whole-body COM of every frame of a clip, on the session's skeleton and body.
fn com_path(session: &Session, clip: &Clip) -> Vec<Vec3> {
    let mut clip = clip.clone();
    clip.skeleton = session.skeleton.clone();
    recoil::engine::response::com_path(&session.body, &clip)
}

/// A session on the held-out clip (position `pos` in the index) at frame `p`.
fn session_at(engine: &Engine, clip: &Clip, pos: usize, p: usize, mode: Mode) -> Session {
    let mut s = engine
        .session(&clip.skeleton.topology_id(), 70.0, 1.78)
        .unwrap();
    let dt = clip.frame_time;
    match mode {
        Mode::Played => {
            let n = engine.index.load().clips.len();
            s.set_playhead(pos, p as f32 * dt, n).unwrap();
        }
        Mode::Streamed | Mode::StreamedWithPath => {
            for f in p - (HISTORY / dt) as usize..=p {
                s.push_pose(Pose {
                    time: f as f64 * dt as f64,
                    root: clip.root_translation[f],
                    rotations: clip.frame_rotations(f).to_vec(),
                })
                .unwrap();
            }
        }
    }
    s
}

/// The continuation's COM path after a push of `force` (heading or world frame) and the
/// retrieval's (S, cost) figures.
fn push(
    engine: &Engine,
    s: &Session,
    force: Vec3,
    frame: ForceFrame,
    exertion: Exertion,
    intended_path: &[PathPoint],
) -> (Vec<Vec3>, Vec<(f32, f32)>) {
    let r = engine
        .react(
            s,
            &Perturbation {
                joint: exertion,
                force,
                frame,
                duration: DURATION,
                intended_path: intended_path.to_vec(),
            },
        )
        .unwrap();
    assert!((r.frame_time - s.frame_time).abs() < 1e-6);
    let cont = recoil::engine::eval::clip_of(s, &r.continuation, r.frame_time);
    let mut scores = vec![(r.retrieval.score, r.retrieval.cost)];
    scores.extend(r.retrieval.runner_ups.iter().map(|u| (u.score, u.cost)));
    (com_path(s, &cont), scores)
}

/// What to push with.
#[derive(Clone, Copy, Debug)]
struct Spec {
    direction: Direction,
    strength: Strength,
    exertion: Exertion,
    frame: ForceFrame,
    time: f32,
}

fn push_case(
    engine: &Engine,
    clip: &Clip,
    pos: usize,
    motion: MotionType,
    mode: Mode,
    k: Spec,
) -> Case {
    let dt = clip.frame_time;
    let p = (k.time / dt).round() as usize;
    let s = session_at(engine, clip, pos, p, mode);
    // The force from the test's own reading of the character's facing.
    let (fwd, left) = forward_left(clip, p);
    let travel = (clip.root_translation[p] - clip.root_translation[p - 15]).with_y(0.0);
    let impulse = k.strength.nominal_impulse();
    let heading_force = k.direction.unit_force() * impulse / DURATION;
    let world_force = left * heading_force.x + fwd * heading_force.z;
    let force = match k.frame {
        ForceFrame::Heading => heading_force,
        ForceFrame::World => world_force,
    };
    // The capture's root every 0.1 s for 1.6 s after the push.
    let path: Vec<PathPoint> = match mode {
        Mode::StreamedWithPath => (1..=16)
            .map(|i| ((i as f32 * 0.1 / dt).round() as usize).max(1))
            .map(|g| PathPoint {
                time: g as f32 * dt,
                position: clip.root_translation[p + g],
            })
            .collect(),
        _ => Vec::new(),
    };
    let (c, scores) = push(engine, &s, force, k.frame, k.exertion, &path);
    let captured = com_path(&s, &clip.slice(p, p + c.len()));
    let reference = match mode {
        Mode::Played | Mode::StreamedWithPath => captured.clone(),
        // Half-way between this push and the reversed one.
        Mode::Streamed => {
            let (r, _) = push(engine, &s, -force, k.frame, k.exertion, &path);
            c.iter().zip(&r).map(|(a, b)| (*a + *b) / 2.0).collect()
        }
    };
    let at = |path: &[Vec3], t: f32| path[((t / dt).round() as usize).min(path.len() - 1)];
    let rel = |t: f32| (at(&c, t) - at(&reference, t)).with_y(0.0);
    let dir = world_force.normalize();
    let d = rel(0.5);
    let dv = (rel(0.25) - rel(0.15)).dot(dir) / 0.1;
    Case {
        motion,
        mode,
        spec: k,
        along: d.dot(dir),
        across: d.dot(Vec3::Y.cross(dir)),
        dv_ratio: dv / (impulse / s.body.total_mass),
        along_capture: (at(&c, 0.5) - at(&captured, 0.5)).dot(dir),
        scores,
        facing_vs_travel: fwd.dot(travel.normalize_or_zero()),
    }
}

/// 12 pushes on a clip: every direction × strength, at times spread over the clip, exertion
/// points and force frames alternating.
fn cases(engine: &Engine, clip: &Clip, pos: usize, motion: MotionType, mode: Mode) -> Vec<Case> {
    let start = HISTORY + 0.5;
    let span = clip.duration() - start - 2.5;
    assert!(span > 6.0, "the held-out clip is long enough");
    (0..12)
        .map(|k| {
            let spec = Spec {
                direction: Direction::ALL[k % 4],
                strength: Strength::ALL[k / 4],
                exertion: Exertion::ALL[(k + k / 4) % 4],
                frame: if k % 2 == 0 {
                    ForceFrame::Heading
                } else {
                    ForceFrame::World
                },
                time: start + span * k as f32 / 12.0,
            };
            push_case(engine, clip, pos, motion, mode, spec)
        })
        .collect()
}

/// Fractions of cases moving along the force after 0.5 s, and with Δv within 30 % of J/m.
fn summary(cases: &[Case]) -> (f32, f32) {
    let n = cases.len() as f32;
    let along = cases.iter().filter(|c| c.along > 0.0).count() as f32 / n;
    let dv = cases
        .iter()
        .filter(|c| (c.dv_ratio - 1.0).abs() <= 0.3)
        .count() as f32
        / n;
    (along, dv)
}

fn print(c: &Case) {
    let k = &c.spec;
    eprintln!(
        "{:?} {:?} {:?} {:?} {:?} t={:.1}s: along {:+.1} cm, across {:+.1} cm, Δv/(J/m) {:.2}, \
         vs capture {:+.1} cm, S {:.2} cost {:.2}",
        (c.mode, c.motion),
        k.direction,
        k.strength,
        k.frame,
        k.exertion,
        k.time,
        c.along * 100.0,
        c.across * 100.0,
        c.dv_ratio,
        c.along_capture * 100.0,
        c.scores[0].0,
        c.scores[0].1
    );
}

#[tokio::test]
async fn pushes_on_held_out_clips_move_the_body_along_the_force() {
    let tmp = tempfile::tempdir().unwrap();
    let index = database(tmp.path()).await;
    assert!(index.events.iter().any(|e| e.labelled), "simulated events");
    let held: Vec<(usize, MotionType)> = HELD_OUT
        .iter()
        .map(|(rel, m)| {
            let pos = index
                .clips
                .iter()
                .position(|c| c.name == stem(rel))
                .unwrap();
            assert!(
                index
                    .events
                    .iter()
                    .all(|e| e.clip != pos && !e.group.starts_with(&format!("{}@", stem(rel)))),
                "nothing of {rel} can be retrieved"
            );
            (pos, *m)
        })
        .collect();
    let handle = Arc::new(IndexHandle::new(index));
    let engine = Engine::new(handle.clone(), EngineConfig::default());
    // For comparison: the retrieved clip's own path and a constant-velocity nominal future (the
    // engine before the push response).
    let mut before = EngineConfig::default();
    before.response.enabled = false;
    before.predict.periodic_nominal = false;
    let before = Engine::new(handle.clone(), before);
    let mut figures = Vec::new();
    let mut checked = Vec::new();
    for mode in [Mode::Played, Mode::Streamed, Mode::StreamedWithPath] {
        let (mut now, mut old) = (Vec::new(), Vec::new());
        for &(pos, motion) in &held {
            let clip = handle.load().clips[pos].clip.clone();
            now.extend(cases(&engine, &clip, pos, motion, mode));
            old.extend(cases(&before, &clip, pos, motion, mode));
        }
        now.iter().for_each(print);
        let (along, dv) = summary(&now);
        let (along_before, dv_before) = summary(&old);
        figures.push(format!(
            "{mode:?}: moves along the force in {:.0} % of {} (before: {:.0} %); Δv within 30 % \
             of J/m in {:.0} % (before: {:.0} %)",
            along * 100.0,
            now.len(),
            along_before * 100.0,
            dv * 100.0,
            dv_before * 100.0
        ));
        checked.push((mode, along, dv));
        if mode == Mode::Streamed {
            let n = now.iter().filter(|c| c.along_capture > 0.0).count();
            figures.push(format!(
                "Streamed, against the capture's own future: along the force in {n} of {} \
                 (before: {})",
                now.len(),
                old.iter().filter(|c| c.along_capture > 0.0).count()
            ));
        }
        let all = now;
        // The test's frame reading is the character's: walking, it mostly faces where it goes.
        let facing = all
            .iter()
            .filter(|c| c.motion == MotionType::Walk && c.facing_vs_travel > 0.5)
            .count();
        assert!(facing >= 8, "{facing} of 12 walk pushes face their travel");
        // Eq. 8 similarity is in [−1, 1]; the extra costs are their own figure, never negative.
        for c in &all {
            for &(s, cost) in &c.scores {
                assert!((-1.0 - 1e-4..=1.0 + 1e-4).contains(&s), "S = {s}");
                assert!(cost >= 0.0 && cost.is_finite(), "cost = {cost}");
            }
        }
    }
    figures.iter().for_each(|f| eprintln!("{f}"));
    for (mode, along, dv) in checked {
        assert!(
            along >= 0.95,
            "{mode:?}: {:.0} % move along the force",
            along * 100.0
        );
        // Against the capture, Δv over 0.15–0.25 s also holds how the capture's COM moves
        // about its root within a stride, which a root path does not say (±0.1 m/s and more,
        // against J/m = 0.14 m/s at strength A); the reversed-push comparison of plain
        // streaming isolates the force, and there the bar is the issue's.
        let bar = if mode == Mode::StreamedWithPath {
            0.5
        } else {
            0.95
        };
        assert!(
            dv >= bar,
            "{mode:?}: {:.0} % have Δv within 30 %",
            dv * 100.0
        );
    }
}
