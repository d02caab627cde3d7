//! The SQL half of ingest: one batch of encoded clips in one transaction.

use sqlx::SqlitePool;

use super::StoreError;
use super::codec;
use super::prepare::Prepared;

/// A prepared clip with its blobs encoded (CPU work, done off the reactor).
pub(crate) struct ClipRows {
    pub meta: Prepared,
    pub root: Vec<u8>,
    pub rotations: Vec<u8>,
    pub translations: Option<Vec<u8>>,
    pub momenta: Vec<u8>,
    pub headings: Vec<u8>,
    pub event_momenta: Vec<Vec<u8>>,
    pub names_json: String,
    pub parents_json: String,
    /// The file's canonical path: a file whose content changed replaces its older version.
    pub source_path: String,
}

impl ClipRows {
    pub fn encode(p: Prepared) -> ClipRows {
        let c = &p.clip;
        let parents: Vec<i64> = c
            .skeleton
            .parents
            .iter()
            .map(|q| q.map_or(-1, |q| q as i64))
            .collect();
        ClipRows {
            root: codec::vec3s(&c.root_translation),
            rotations: codec::quats(&c.rotations),
            translations: c.translations.as_deref().map(codec::vec3s),
            momenta: codec::vec3s(&p.momenta.values),
            headings: codec::f32s(&p.headings),
            event_momenta: p
                .events
                .iter()
                .map(|e| codec::vec3s(&e.momenta.values))
                .collect(),
            names_json: serde_json::to_string(&c.skeleton.names).expect("names serialise"),
            parents_json: serde_json::to_string(&parents).expect("parents serialise"),
            source_path: std::fs::canonicalize(&p.path)
                .unwrap_or_else(|_| p.path.clone())
                .to_string_lossy()
                .into_owned(),
            meta: p,
        }
    }
}

/// What one committed batch did.
#[derive(Debug, Default, Clone, Copy)]
pub(crate) struct BatchWritten {
    pub clips: usize,
    /// Clips that replaced an earlier version (same content hash).
    pub replaced: usize,
}

/// Test hook: `RECOIL_INGEST_STALL_BATCH=n` makes the n-th batch (1-based) stop forever after
/// writing its first clip, before the commit, so a test can kill the process mid-transaction.
pub(crate) fn stall_batch() -> Option<usize> {
    std::env::var("RECOIL_INGEST_STALL_BATCH")
        .ok()?
        .parse()
        .ok()
}

/// Writes a batch in one transaction; nothing of it is visible unless all of it is.
pub(crate) async fn write_batch(
    pool: &SqlitePool,
    rows: &[ClipRows],
    replace: bool,
    stall: bool,
) -> Result<BatchWritten, StoreError> {
    let mut tx = pool.begin().await?;
    let mut out = BatchWritten::default();
    for r in rows {
        // The same content (with `replace`), or an older content of the same file: replaced.
        let done = sqlx::query(
            "DELETE FROM clips WHERE (content_hash = ?1 AND ?2) OR (source_path = ?3 AND content_hash <> ?1)",
        )
        .bind(&r.meta.hash)
        .bind(replace)
        .bind(&r.source_path)
        .execute(&mut *tx)
        .await?;
        out.replaced += (done.rows_affected() > 0) as usize;
        let kind = skeleton_kind(&mut tx, r).await?;
        let id = insert_clip(&mut tx, r, kind).await?;
        insert_frames(&mut tx, r, id).await?;
        insert_events(&mut tx, r, id).await?;
        out.clips += 1;
        if stall {
            eprintln!(
                "ingest: stalling inside a batch before its commit (RECOIL_INGEST_STALL_BATCH)"
            );
            loop {
                tokio::time::sleep(std::time::Duration::from_secs(3600)).await;
            }
        }
    }
    tx.commit().await?;
    Ok(out)
}

type Tx<'a> = sqlx::Transaction<'a, sqlx::Sqlite>;

async fn skeleton_kind(tx: &mut Tx<'_>, r: &ClipRows) -> Result<i64, StoreError> {
    let p = &r.meta;
    sqlx::query(
        "INSERT INTO skeleton_kinds (topology, joint_count, joint_names, parents, reference, reference_bvh)
         VALUES (?, ?, ?, ?, ?, ?) ON CONFLICT(topology) DO NOTHING",
    )
    .bind(&p.topology)
    .bind(p.clip.joints() as i64)
    .bind(&r.names_json)
    .bind(&r.parents_json)
    .bind(&p.skeleton_json)
    .bind(&p.reference_bvh)
    .execute(&mut **tx)
    .await?;
    Ok(
        sqlx::query_scalar("SELECT id FROM skeleton_kinds WHERE topology = ?")
            .bind(&p.topology)
            .fetch_one(&mut **tx)
            .await?,
    )
}

async fn insert_clip(tx: &mut Tx<'_>, r: &ClipRows, kind: i64) -> Result<i64, StoreError> {
    let p = &r.meta;
    Ok(sqlx::query_scalar(
        "INSERT INTO clips (name, source_path, content_hash, skeleton_kind, skeleton, frame_time,
             frame_count, scale, skip_frames, subject_mass, subject_height, motion,
             motion_labelled, source)
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?) RETURNING id",
    )
    .bind(&p.name)
    .bind(&r.source_path)
    .bind(&p.hash)
    .bind(kind)
    .bind(&p.skeleton_json)
    .bind(p.clip.frame_time)
    .bind(p.clip.frames() as i64)
    .bind(p.scale)
    .bind(p.skip_frames as i64)
    .bind(p.mass)
    .bind(p.height)
    .bind(p.motion.as_str())
    .bind(p.motion_labelled)
    .bind(&p.source)
    .fetch_one(&mut **tx)
    .await?)
}

async fn insert_frames(tx: &mut Tx<'_>, r: &ClipRows, id: i64) -> Result<(), StoreError> {
    sqlx::query(
        "INSERT INTO frames (clip_id, root_translation, rotations, translations) VALUES (?, ?, ?, ?)",
    )
    .bind(id)
    .bind(&r.root)
    .bind(&r.rotations)
    .bind(&r.translations)
    .execute(&mut **tx)
    .await?;
    let m = &r.meta.momenta;
    sqlx::query(
        "INSERT INTO clip_momenta (clip_id, interval, samples, joints, headings, momenta)
         VALUES (?, ?, ?, ?, ?, ?)",
    )
    .bind(id)
    .bind(m.interval)
    .bind(m.len() as i64)
    .bind(m.joints as i64)
    .bind(&r.headings)
    .bind(&r.momenta)
    .execute(&mut **tx)
    .await?;
    Ok(())
}

async fn insert_events(tx: &mut Tx<'_>, r: &ClipRows, id: i64) -> Result<(), StoreError> {
    for (e, blob) in r.meta.events.iter().zip(&r.event_momenta) {
        sqlx::query(
            "INSERT INTO events (clip_id, frame, motion, exertion, strength, direction, force_x,
                 force_y, force_z, duration, impulse, labelled, score, samples, momenta, grp,
                 outcome)
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
        )
        .bind(id)
        .bind(e.frame as i64)
        .bind(e.key.motion.as_str())
        .bind(e.key.exertion.as_str())
        .bind(e.key.strength.as_str())
        .bind(e.key.direction.as_str())
        .bind(e.force.x)
        .bind(e.force.y)
        .bind(e.force.z)
        .bind(e.duration)
        .bind(e.impulse)
        .bind(e.labelled)
        .bind(e.score)
        .bind(e.momenta.len() as i64)
        .bind(blob)
        .bind(&e.group)
        .bind(e.outcome.map(|o| o.as_str()))
        .execute(&mut **tx)
        .await?;
    }
    Ok(())
}
