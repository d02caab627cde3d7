//! A database written by the first migration only is upgraded on open, its rows kept.

use glam::{Quat, Vec3};
use recoil::store::{self, codec};
use sqlx::migrate::Migrator;

#[tokio::test]
async fn a_version_1_database_is_upgraded_on_open() {
    let tmp = tempfile::tempdir().unwrap();
    // The first migration alone, as an older build would have shipped it.
    let old = tmp.path().join("migrations");
    std::fs::create_dir(&old).unwrap();
    let first = concat!(env!("CARGO_MANIFEST_DIR"), "/migrations/0001_initial.sql");
    std::fs::copy(first, old.join("0001_initial.sql")).unwrap();
    let db = tmp.path().join("old.db");
    {
        let pool = store::open_unmigrated(&db).await.unwrap();
        Migrator::new(old.as_path())
            .await
            .unwrap()
            .run(&pool)
            .await
            .unwrap();
        seed_version_1(&pool).await;
        let cols: Vec<String> = sqlx::query_scalar("SELECT name FROM pragma_table_info('events')")
            .fetch_all(&pool)
            .await
            .unwrap();
        assert!(!cols.contains(&"grp".to_string()), "really the old schema");
        pool.close().await;
    }
    let pool = store::open(&db).await.unwrap();
    let versions: Vec<i64> =
        sqlx::query_scalar("SELECT version FROM _sqlx_migrations ORDER BY version")
            .fetch_all(&pool)
            .await
            .unwrap();
    assert_eq!(versions, vec![1, 2, 3, 4]);
    let (grp, source): (String, Option<String>) =
        sqlx::query_as("SELECT e.grp, c.source FROM events e JOIN clips c ON c.id = e.clip_id")
            .fetch_one(&pool)
            .await
            .unwrap();
    assert_eq!(
        grp, "old_clip@0.500",
        "groups backfilled from clip name and push time"
    );
    assert_eq!(source, None);
    let outcome: Option<String> = sqlx::query_scalar("SELECT outcome FROM events")
        .fetch_one(&pool)
        .await
        .unwrap();
    assert_eq!(outcome, None, "an older event has no outcome");
    let index = store::load_index(&pool).await.unwrap();
    assert_eq!((index.clips.len(), index.events.len()), (1, 1));
    assert_eq!(index.events[0].momenta[1], Vec3::new(1.0, 2.0, 3.0));
    assert_eq!(index.clips[0].clip.rotations[3], Quat::from_rotation_y(0.5));
    let ok: String = sqlx::query_scalar("PRAGMA integrity_check")
        .fetch_one(&pool)
        .await
        .unwrap();
    assert_eq!(ok, "ok");
}

/// One clip (2 joints, 2 frames at 2 Hz) and one event at its last frame, in the version-1 schema.
async fn seed_version_1(pool: &store::SqlitePool) {
    let skel = r#"{"names":["Hips","Spine"],"parents":[null,0],"offsets":[[0,0,0],[0,0.1,0]],"end_sites":[],"channels":[["Xposition","Yposition","Zposition","Zrotation","Yrotation","Xrotation"],["Zrotation","Yrotation","Xrotation"]]}"#;
    sqlx::query(
        "INSERT INTO skeleton_kinds (id, topology, joint_count, joint_names, parents, reference, reference_bvh)
         VALUES (1, 'abc', 2, '[\"Hips\",\"Spine\"]', '[-1,0]', ?, 'HIERARCHY')",
    )
    .bind(skel)
    .execute(pool)
    .await
    .unwrap();
    sqlx::query(
        "INSERT INTO clips (id, name, source_path, content_hash, skeleton_kind, skeleton, frame_time,
             frame_count, scale, subject_mass, subject_height, motion, motion_labelled)
         VALUES (1, 'old_clip', '/old/old_clip.bvh', 'h1', 1, ?, 0.5, 2, 0.01, 70, 1.78, 'walk', 1)",
    )
    .bind(skel)
    .execute(pool)
    .await
    .unwrap();
    let rot = [
        Quat::IDENTITY,
        Quat::IDENTITY,
        Quat::IDENTITY,
        Quat::from_rotation_y(0.5),
    ];
    sqlx::query("INSERT INTO frames (clip_id, root_translation, rotations) VALUES (1, ?, ?)")
        .bind(codec::vec3s(&[Vec3::ZERO, Vec3::X]))
        .bind(codec::quats(&rot))
        .execute(pool)
        .await
        .unwrap();
    sqlx::query(
        "INSERT INTO clip_momenta (clip_id, interval, samples, joints, headings, momenta)
         VALUES (1, 0.1666667, 1, 2, ?, ?)",
    )
    .bind(codec::f32s(&[0.0]))
    .bind(codec::vec3s(&[Vec3::ZERO, Vec3::ONE]))
    .execute(pool)
    .await
    .unwrap();
    sqlx::query(
        "INSERT INTO events (clip_id, frame, motion, exertion, strength, direction, force_x, force_y,
             force_z, duration, impulse, labelled, samples, momenta)
         VALUES (1, 1, 'walk', 'back', 'b', 'front', 0, 0, -200, 0.1, 20, 1, 1, ?)",
    )
    .bind(codec::vec3s(&[Vec3::ZERO, Vec3::new(1.0, 2.0, 3.0)]))
    .execute(pool)
    .await
    .unwrap();
}
