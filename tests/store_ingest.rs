//! Ingest into a real SQLite file, reopen, and check what came back against the same
//! quantities computed in memory. Data: a few short real captures (CMU runs, a LAFAN1 run
//! segment) and a labelled set made by a manifest with made-up perturbation labels over other
//! real files.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::Vec3;
use recoil::labels::{Direction, Exertion, MotionType, Strength, SubsetKey};
use recoil::mocap::manifest::Manifest;
use recoil::mocap::{LoadOptions, Scale, bvh};
use recoil::physics::body::BodyModel;
use recoil::physics::momentum::{self, SAMPLE_INTERVAL, SAMPLES_PER_MATCH};
use recoil::store::{self, IngestOptions, ingest::NoProgress};

fn data() -> PathBuf {
    let d = recoil::mocap::data_dir().expect("shared mocap folder (set RECOIL_MOCAP_DIR)");
    std::fs::canonicalize(d).unwrap()
}

const REAL: [&str; 3] = [
    "cmu/run/09_01.bvh",
    "cmu/run/09_02.bvh",
    "lafan1/segments/multipleActions1_subject1_run.bvh",
];

/// A simulated-like labelled set: real files, made-up labels, `source` naming a base clip.
fn labelled_manifest(root: &Path, strength_of_first: &str) -> String {
    format!(
        r#"root = "{root}"
[defaults]
subject_mass = 80.0

[[clip]]
path = "cmu/run/09_03.bvh"
motion = "run"
skip_frames = 1
source = "cmu/run/09_01.bvh"
[[clip.perturbation]]
frame = 30
exertion = "back"
strength = "{strength_of_first}"
direction = "front"
force = [0.0, 0.0, -200.0]
duration = 0.1
impulse = 20.0
[[clip.perturbation]]
frame = 60
exertion = "left_shoulder"
strength = "c"
direction = "right"
force = [400.0, 0.0, 0.0]
duration = 0.1
impulse = 40.0

[[clip]]
path = "cmu/run/09_04.bvh"
motion = "run"
skip_frames = 1
source = "cmu/run/09_01.bvh"
[[clip.perturbation]]
frame = 30
exertion = "back"
strength = "b"
direction = "front"
force = [0.0, 0.0, -180.0]
duration = 0.1
impulse = 18.0

[[clip]]
path = "lafan1/segments/multipleActions1_subject1_run2.bvh"
motion = "walk"
subject_height = 1.7
[[clip.perturbation]]
frame = 100
exertion = "waist"
strength = "a"
direction = "back"
force = [0.0, 0.0, 90.0]
duration = 0.1
impulse = 9.0
"#,
        root = root.display()
    )
}

fn write_manifest(dir: &Path, text: &str) -> Manifest {
    let p = dir.join("labels.toml");
    std::fs::write(&p, text).unwrap();
    Manifest::load(&p).unwrap()
}

async fn ingest(
    pool: &store::SqlitePool,
    files: &[PathBuf],
    o: &IngestOptions,
) -> store::IngestReport {
    store::ingest(pool, files, o, Arc::new(NoProgress))
        .await
        .unwrap()
}

#[tokio::test]
async fn ingest_reopen_and_compare_with_memory() {
    let (d, tmp) = (data(), tempfile::tempdir().unwrap());
    let db = tmp.path().join("t.db");
    let real: Vec<PathBuf> = REAL.iter().map(|p| d.join(p)).collect();
    let m = write_manifest(tmp.path(), &labelled_manifest(&d, "b"));
    {
        let pool = store::open(&db).await.unwrap();
        let r = ingest(
            &pool,
            &real,
            &IngestOptions {
                batch_size: 2,
                ..Default::default()
            },
        )
        .await;
        assert_eq!((r.ingested, r.batches, r.failed.len()), (3, 2, 0), "{r:?}");
        let files = store::ingest::manifest_files(&m);
        let o = IngestOptions {
            manifest: Some(m.clone()),
            ..Default::default()
        };
        let r = ingest(&pool, &files, &o).await;
        assert_eq!((r.ingested, r.events), (3, 4), "{r:?}");
        pool.close().await;
    }
    // Reopen: everything must come from the file.
    let pool = store::open(&db).await.unwrap();
    let s = store::stats(&pool).await.unwrap();
    assert_eq!((s.clips, s.events, s.schema_version), (6, 4, 4));
    // Motion types: the manifest's for the labelled set (run, run, walk), the analysis
    // classifier's for the three unlabelled captures.
    let runs = s.motion_types.iter().find(|m| m.motion == "run").unwrap();
    assert_eq!(runs.labelled, 2, "{:?}", s.motion_types);
    let labelled: i64 = s.motion_types.iter().map(|m| m.labelled).sum();
    assert_eq!(labelled, 3, "{:?}", s.motion_types);
    assert_eq!(s.skeletons.len(), 2, "CMU Daz and LAFAN1 topologies");
    let back_b: Vec<_> = s.subsets.iter().filter(|x| x.exertion == "back").collect();
    assert_eq!(back_b.len(), 1);
    assert_eq!(
        (
            back_b[0].events,
            back_b[0].clips,
            back_b[0].strength.as_str()
        ),
        (2, 2, "b")
    );

    let index = store::load_index(&pool).await.unwrap();
    assert_eq!((index.clips.len(), index.events.len()), (6, 4));
    let key = SubsetKey {
        motion: MotionType::Run,
        exertion: Exertion::Back,
        strength: Strength::B,
        direction: Direction::Front,
    };
    let cmu = index.clips.iter().find(|c| c.name == "09_03").unwrap();
    let sub = &index.subsets[&(cmu.topology.clone(), key)];
    assert_eq!(sub.events.len(), 2);
    assert_eq!(
        sub.lanes.len(),
        2 * sub.stride() * recoil::engine::index::LANES
    );

    // The same clip and momenta, computed in memory from the file.
    let mut clip = bvh::read_file(d.join("cmu/run/09_03.bvh")).unwrap();
    clip.apply(&LoadOptions {
        scale: Scale::Auto,
        fps: None,
        skip_frames: 1,
        ..Default::default()
    });
    assert_eq!(cmu.clip.frames(), clip.frames());
    assert_eq!(
        cmu.clip.rotations, clip.rotations,
        "frames round-trip bit for bit"
    );
    assert_eq!(cmu.clip.root_translation, clip.root_translation);
    assert_eq!((cmu.mass, cmu.height), (80.0, 1.78));
    let body = BodyModel::new(&clip.skeleton, 80.0, 1.78);
    let (_, local, _) = momentum::clip_momenta(&body, &clip);
    let dt = clip.frame_time;
    let e = index
        .events
        .iter()
        .find(|e| index.clips[e.clip].name == "09_03" && e.frame == 60)
        .unwrap();
    let want = momentum::resample(
        &local,
        clip.joints(),
        dt,
        60.0 * dt,
        SAMPLE_INTERVAL,
        SAMPLES_PER_MATCH,
    );
    assert_eq!(
        want.len(),
        SAMPLES_PER_MATCH.min(e.momenta.len() / clip.joints())
    );
    assert_eq!(
        e.momenta, want.values,
        "event momenta as computed in memory"
    );
    assert!(
        e.momenta.iter().any(|v| v.length() > 0.1),
        "momenta are not all zero"
    );
    assert_eq!(e.force_heading, Vec3::new(400.0, 0.0, 0.0));
    assert_eq!(
        e.group,
        format!("09_01@{:.3}", 60.0 * dt),
        "group = base clip + push time"
    );
    assert!(e.labelled);
    let (interval, joints, all) = store::load::clip_momenta(&pool, cmu.id).await.unwrap();
    let whole = momentum::resample(&local, clip.joints(), dt, 0.0, SAMPLE_INTERVAL, usize::MAX);
    assert_eq!((interval, joints), (SAMPLE_INTERVAL, clip.joints()));
    assert_eq!(all, whole.values, "clip momenta every 1/6 s");
}

#[tokio::test]
async fn reingest_is_a_no_op_and_replace_reprocesses() {
    let (d, tmp) = (data(), tempfile::tempdir().unwrap());
    let db = tmp.path().join("t.db");
    let pool = store::open(&db).await.unwrap();
    let m = write_manifest(tmp.path(), &labelled_manifest(&d, "b"));
    let files = store::ingest::manifest_files(&m);
    let o = IngestOptions {
        manifest: Some(m),
        ..Default::default()
    };
    assert_eq!(ingest(&pool, &files, &o).await.ingested, 3);
    let ids: Vec<i64> = sqlx::query_scalar("SELECT id FROM clips ORDER BY id")
        .fetch_all(&pool)
        .await
        .unwrap();

    let again = ingest(&pool, &files, &o).await;
    assert_eq!((again.ingested, again.unchanged, again.batches), (0, 3, 0));
    let ids2: Vec<i64> = sqlx::query_scalar("SELECT id FROM clips ORDER BY id")
        .fetch_all(&pool)
        .await
        .unwrap();
    assert_eq!(ids, ids2, "nothing rewritten");

    // Same files, relabelled: a plain re-ingest keeps the old labels, --replace takes the new.
    let m2 = write_manifest(tmp.path(), &labelled_manifest(&d, "a"));
    let o2 = IngestOptions {
        manifest: Some(m2),
        ..Default::default()
    };
    assert_eq!(ingest(&pool, &files, &o2).await.unchanged, 3);
    let o2 = IngestOptions {
        replace: true,
        ..o2
    };
    let r = ingest(&pool, &files, &o2).await;
    assert_eq!((r.ingested, r.replaced, r.events), (3, 3, 4), "{r:?}");
    let s = store::stats(&pool).await.unwrap();
    assert_eq!((s.clips, s.events), (3, 4), "replaced, not duplicated");
    assert!(
        s.subsets
            .iter()
            .any(|x| x.exertion == "back" && x.strength == "a")
    );
    for t in ["frames", "clip_momenta"] {
        let n: i64 = sqlx::query_scalar(sqlx::AssertSqlSafe(format!("SELECT COUNT(*) FROM {t}")))
            .fetch_one(&pool)
            .await
            .unwrap();
        assert_eq!(n, 3, "no orphaned {t} rows");
    }
}

#[tokio::test]
async fn reload_swaps_the_index_while_old_snapshots_stay_valid() {
    let (d, tmp) = (data(), tempfile::tempdir().unwrap());
    let pool = store::open(&tmp.path().join("t.db")).await.unwrap();
    ingest(&pool, &[d.join(REAL[0])], &IngestOptions::default()).await;
    let handle = recoil::engine::index::IndexHandle::new(store::load_index(&pool).await.unwrap());
    let before = handle.load();
    let m = write_manifest(tmp.path(), &labelled_manifest(&d, "b"));
    let files = store::ingest::manifest_files(&m);
    ingest(
        &pool,
        &files,
        &IngestOptions {
            manifest: Some(m),
            ..Default::default()
        },
    )
    .await;
    let s = store::reload(&pool, &handle).await.unwrap();
    assert_eq!((s.clips, s.events), (4, 4));
    assert!(s.bytes_per_event > 0.0 && s.heap_bytes > 0);
    let after = handle.load();
    assert_eq!(
        (before.clips.len(), before.events.len()),
        (1, 0),
        "old snapshot unchanged"
    );
    assert_eq!((after.clips.len(), after.events.len()), (4, 4));
    assert_eq!(before.clips[0].clip.frames(), after.clips[0].clip.frames());
}

#[tokio::test]
async fn a_file_whose_content_changed_replaces_its_old_version() {
    let (d, tmp) = (data(), tempfile::tempdir().unwrap());
    let pool = store::open(&tmp.path().join("t.db")).await.unwrap();
    let file = tmp.path().join("clip.bvh");
    std::fs::copy(d.join("cmu/run/09_01.bvh"), &file).unwrap();
    let o = IngestOptions::default();
    assert_eq!(
        ingest(&pool, std::slice::from_ref(&file), &o)
            .await
            .ingested,
        1
    );
    std::fs::copy(d.join("cmu/run/09_02.bvh"), &file).unwrap();
    let r = ingest(&pool, std::slice::from_ref(&file), &o).await;
    assert_eq!((r.ingested, r.replaced), (1, 1), "{r:?}");
    let frames: Vec<i64> = sqlx::query_scalar("SELECT frame_count FROM clips")
        .fetch_all(&pool)
        .await
        .unwrap();
    assert_eq!(
        frames,
        vec![130],
        "only the new content (09_02 minus its T-pose)"
    );
}
