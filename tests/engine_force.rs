//! Reactions go with the force, on real captures held out of the database.
//!
//! The database: LAFAN1 walks and runs (one skeleton kind) with a real simulated labelled set
//! (`recoil simulate-pushes` on those clips), ingested into a temporary SQLite file and loaded
//! back. One walk and one run are held out of all of it. Each held-out clip is streamed to a
//! session (2 s of poses at its own 30 fps) and pushed from the front, back, left and right at
//! strengths A, B and C; the continuation's centre of mass is compared with the clip's own
//! future after the push (what the character does unpushed), all in the world frame the poses
//! came in.
//!
//! Figures are printed (`--nocapture`) beside the assertions.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::Vec3;
use recoil::engine::{Engine, EngineConfig, ForceFrame, IndexHandle, Perturbation, Pose, Session};
use recoil::labels::{Direction, Exertion, MotionType, Strength};
use recoil::mocap::manifest::{ClipEntry, Manifest};
use recoil::mocap::{Clip, bvh, kinematics};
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
    ("lafan1/segments/obstacles2_subject2_run.bvh", MotionType::Run),
    ("lafan1/segments/pushAndStumble1_subject2_jog.bvh", MotionType::Run),
    ("lafan1/segments/pushAndStumble1_subject3_jog.bvh", MotionType::Run),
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
/// over the sample plan), through SQLite.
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
    for m in [bases, simulated] {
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
    index
}

fn load_held_out(root: &Path, rel: &str, motion: MotionType) -> Clip {
    let m = manifest(root, &[(rel, motion)]);
    let mut clip = bvh::read_file(m.resolve(&m.clips[0])).unwrap();
    clip.apply(&m.load_options(&m.clips[0]));
    clip
}

/// One push on a held-out clip and what the continuation did, relative to the clip's own future.
#[derive(Debug)]
struct Case {
    motion: MotionType,
    direction: Direction,
    strength: Strength,
    frame: ForceFrame,
    /// Push time (s into the clip).
    time: f32,
    /// COM displacement along the force after 0.5 s (m), relative to the nominal future.
    along: f32,
    /// ... and across it (m).
    across: f32,
    /// Relative COM velocity along the force at 0.2 s (m/s) over J/m.
    dv_ratio: f32,
    /// Eq. 8 similarity and extra cost of the retrieved event, and of the runner-ups.
    scores: Vec<(f32, f32)>,
    /// The character's facing (from its hips) against its direction of travel (cosine).
    facing_vs_travel: f32,
}

/// The character's forward direction at a frame, from its own hips (the heading convention:
/// facing is perpendicular to right→left hip, +X of the heading frame is its left), and its
/// left (up × forward).
fn forward_left(clip: &Clip, f: usize) -> (Vec3, Vec3) {
    let joint = |name: &str| clip.skeleton.index_of(name).expect("a LAFAN1 hip joint");
    let pos = kinematics::frame_positions(clip, f);
    let across = pos[joint("LeftUpLeg")] - pos[joint("RightUpLeg")];
    let fwd = across.cross(Vec3::Y).with_y(0.0).normalize();
    (fwd, Vec3::Y.cross(fwd))
}

/// Whole-body COM of every frame of a clip (the session's body model).
fn com_path(session: &Session, clip: &Clip) -> Vec<Vec3> {
    let poses = kinematics::forward_kinematics(clip);
    (0..clip.frames())
        .map(|f| {
            session
                .body
                .com(poses.frame_positions(f), poses.frame_orientations(f))
        })
        .collect()
}

#[allow(clippy::too_many_arguments)]
fn push_case(
    engine: &Engine,
    clip: &Clip,
    motion: MotionType,
    time: f32,
    direction: Direction,
    strength: Strength,
    exertion: Exertion,
    frame: ForceFrame,
) -> Case {
    let topology = clip.skeleton.topology_id();
    let mut s = engine.session(&topology, 70.0, 1.78).unwrap();
    let dt = clip.frame_time;
    let p = (time / dt).round() as usize;
    let first = p - (HISTORY / dt) as usize;
    for f in first..=p {
        s.push_pose(Pose {
            time: f as f64 * dt as f64,
            root: clip.root_translation[f],
            rotations: clip.frame_rotations(f).to_vec(),
        })
        .unwrap();
    }
    // The force from the test's own reading of the character's facing.
    let (fwd, left) = forward_left(clip, p);
    let travel = (clip.root_translation[p] - clip.root_translation[p - 15]).with_y(0.0);
    let impulse = strength.nominal_impulse();
    let heading_force = direction.unit_force() * impulse / DURATION;
    let world_force = left * heading_force.x + fwd * heading_force.z;
    let force = match frame {
        ForceFrame::Heading => heading_force,
        ForceFrame::World => world_force,
    };
    let r = engine
        .react(
            &s,
            &Perturbation {
                joint: exertion,
                force,
                frame,
                duration: DURATION,
            },
        )
        .unwrap();
    assert!((r.frame_time - dt).abs() < 1e-6, "continuation at the clip's rate");
    let cont = recoil::engine::eval::clip_of(&s, &r.continuation, r.frame_time);
    let mut nominal = clip.slice(p, p + cont.frames());
    nominal.skeleton = s.skeleton.clone();
    let (c, n) = (com_path(&s, &cont), com_path(&s, &nominal));
    let rel = |t: f32| {
        let k = ((t / dt).round() as usize).min(c.len() - 1);
        (c[k] - n[k]).with_y(0.0)
    };
    let dir = world_force.normalize();
    let d = rel(0.5);
    let dv = (rel(0.25) - rel(0.15)).dot(dir) / 0.1;
    let mut scores = vec![(r.retrieval.score, r.retrieval.cost)];
    scores.extend(r.retrieval.runner_ups.iter().map(|u| (u.score, u.cost)));
    Case {
        motion,
        direction,
        strength,
        frame,
        time,
        along: d.dot(dir),
        across: d.dot(Vec3::Y.cross(dir)),
        dv_ratio: dv / (impulse / s.body.total_mass),
        scores,
        facing_vs_travel: fwd.dot(travel.normalize_or_zero()),
    }
}

/// 12 pushes on a clip: every direction × strength, at times spread over the clip, exertion
/// points and force frames alternating.
fn cases(engine: &Engine, clip: &Clip, motion: MotionType) -> Vec<Case> {
    let start = HISTORY + 0.5;
    let span = clip.duration() - start - 2.5;
    assert!(span > 6.0, "the held-out clip is long enough");
    (0..12)
        .map(|k| {
            let direction = Direction::ALL[k % 4];
            let strength = Strength::ALL[k / 4];
            let exertion = Exertion::ALL[(k + k / 4) % 4];
            let frame = if k % 2 == 0 {
                ForceFrame::Heading
            } else {
                ForceFrame::World
            };
            let time = start + span * k as f32 / 12.0;
            push_case(
                engine, clip, motion, time, direction, strength, exertion, frame,
            )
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

#[tokio::test]
async fn pushes_on_held_out_clips_move_the_body_along_the_force() {
    let tmp = tempfile::tempdir().unwrap();
    let index = database(tmp.path()).await;
    let names: Vec<&str> = index.clips.iter().map(|c| c.name.as_str()).collect();
    for (rel, _) in HELD_OUT {
        let stem = Path::new(rel).file_stem().unwrap().to_str().unwrap();
        assert!(
            !names.iter().any(|n| n.contains(stem)),
            "{stem} is held out of the database"
        );
    }
    assert!(index.events.iter().any(|e| e.labelled), "simulated events");
    let handle = Arc::new(IndexHandle::new(index));
    let engine = Engine::new(handle.clone(), EngineConfig::default());
    // For comparison: the retrieved clip's own path and a constant-velocity nominal future (the
    // engine before the push response).
    let mut before = EngineConfig::default();
    before.response.enabled = false;
    before.predict.periodic_nominal = false;
    let before = Engine::new(handle, before);
    let root = mocap();
    let (mut all, mut old) = (Vec::new(), Vec::new());
    for (rel, motion) in HELD_OUT {
        let clip = load_held_out(&root, rel, motion);
        all.extend(cases(&engine, &clip, motion));
        old.extend(cases(&before, &clip, motion));
    }
    for c in &all {
        eprintln!(
            "{:?} {:?} {:?} {:?} t={:.1}s: along {:+.1} cm, across {:+.1} cm, Δv/(J/m) {:.2}, facing·travel {:.2}, S {:.2} cost {:.2}",
            c.motion,
            c.direction,
            c.strength,
            c.frame,
            c.time,
            c.along * 100.0,
            c.across * 100.0,
            c.dv_ratio,
            c.facing_vs_travel,
            c.scores[0].0,
            c.scores[0].1
        );
    }
    let (along, dv_ok) = summary(&all);
    let (along_before, dv_before) = summary(&old);
    eprintln!(
        "moves along the force: {:.0} % of {} (before: {:.0} %); Δv within 30 % of J/m: {:.0} % (before: {:.0} %)",
        along * 100.0,
        all.len(),
        along_before * 100.0,
        dv_ok * 100.0,
        dv_before * 100.0
    );
    // The test's frame reading is the character's: walking, it faces where it goes.
    let facing = all
        .iter()
        .filter(|c| c.motion == MotionType::Walk && c.facing_vs_travel > 0.5)
        .count();
    assert!(facing >= 10, "{facing} of 12 walk pushes face their travel");
    // Eq. 8 similarity is in [−1, 1]; the extra costs are their own figure, never negative.
    for c in &all {
        for &(s, cost) in &c.scores {
            assert!((-1.0 - 1e-4..=1.0 + 1e-4).contains(&s), "S = {s}");
            assert!(cost >= 0.0 && cost.is_finite(), "cost = {cost}");
        }
    }
    assert!(along >= 0.95, "{:.0} % move along the force", along * 100.0);
    assert!(dv_ok >= 0.95, "{:.0} % have Δv within 30 %", dv_ok * 100.0);
}
