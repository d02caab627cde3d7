//! The loader: the whole database into the engine's in-memory [`Index`].

use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use glam::Vec3;
use rayon::prelude::*;
use sqlx::SqlitePool;

use super::{StoreError, blocking, codec};
use crate::engine::index::{ClipRecord, EventRecord, Index, IndexHandle};
use crate::labels::{Direction, Exertion, MotionType, Strength, SubsetKey};
use crate::mocap::{Clip, Skeleton};

#[derive(sqlx::FromRow)]
struct ClipRow {
    id: i64,
    name: String,
    topology: String,
    motion: String,
    skeleton: String,
    frame_time: f64,
    frame_count: i64,
    subject_mass: f64,
    subject_height: f64,
    root_translation: Vec<u8>,
    rotations: Vec<u8>,
    translations: Option<Vec<u8>>,
}

#[derive(sqlx::FromRow)]
struct EventRow {
    id: i64,
    clip_id: i64,
    frame: i64,
    motion: String,
    exertion: String,
    strength: String,
    direction: String,
    force_x: f64,
    force_y: f64,
    force_z: f64,
    impulse: f64,
    labelled: bool,
    grp: String,
    outcome: Option<String>,
    samples: i64,
    momenta: Vec<u8>,
}

/// Figures of one load.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct LoadStats {
    pub clips: usize,
    pub events: usize,
    pub subsets: usize,
    /// Wall time from the first query to the built index.
    pub elapsed: Duration,
    /// Of which: reading the rows from SQLite (the rest decodes blobs and packs subsets).
    pub fetch: Duration,
    /// [`Index::heap_bytes`]: packed subsets, event momenta and clip frames.
    pub heap_bytes: usize,
    /// Bytes per event held for retrieval: packed subset arrays plus the event's own record and
    /// momenta (clip frames excluded), averaged over events.
    pub bytes_per_event: f64,
}

/// Loads every clip and event into an [`Index`].
pub async fn load_index(pool: &SqlitePool) -> Result<Index, StoreError> {
    Ok(load_index_with_stats(pool).await?.0)
}

/// [`load_index`] with its figures.
pub async fn load_index_with_stats(pool: &SqlitePool) -> Result<(Index, LoadStats), StoreError> {
    let start = Instant::now();
    let clips: Vec<ClipRow> = sqlx::query_as(
        "SELECT c.id, c.name, k.topology, c.motion, c.skeleton, c.frame_time, c.frame_count,
                c.subject_mass, c.subject_height, f.root_translation, f.rotations, f.translations
         FROM clips c JOIN skeleton_kinds k ON k.id = c.skeleton_kind
         JOIN frames f ON f.clip_id = c.id ORDER BY c.id",
    )
    .fetch_all(pool)
    .await?;
    let events: Vec<EventRow> = sqlx::query_as(
        "SELECT id, clip_id, frame, motion, exertion, strength, direction, force_x, force_y,
                force_z, impulse, labelled, grp, outcome, samples, momenta
         FROM events ORDER BY id",
    )
    .fetch_all(pool)
    .await?;
    let fetched = start.elapsed();
    let index = blocking(move || build(clips, events)).await??;
    let n = index.events.len();
    let stats = LoadStats {
        clips: index.clips.len(),
        events: n,
        subsets: index.subsets.len(),
        elapsed: start.elapsed(),
        fetch: fetched,
        heap_bytes: index.heap_bytes(),
        bytes_per_event: if n == 0 {
            0.0
        } else {
            index.event_bytes() as f64 / n as f64
        },
    };
    tracing::info!(
        clips = stats.clips,
        events = n,
        ms = stats.elapsed.as_millis() as u64,
        "index loaded"
    );
    Ok((index, stats))
}

/// Loads a fresh index and swaps it into `handle`; readers holding the old one keep it.
pub async fn reload(pool: &SqlitePool, handle: &IndexHandle) -> Result<LoadStats, StoreError> {
    let (index, stats) = load_index_with_stats(pool).await?;
    handle.store(index);
    Ok(stats)
}

fn corrupt(table: &'static str, id: i64, message: impl ToString) -> StoreError {
    StoreError::Corrupt {
        table,
        id,
        message: message.to_string(),
    }
}

fn build(clips: Vec<ClipRow>, events: Vec<EventRow>) -> Result<Index, StoreError> {
    let clips: Vec<ClipRecord> = clips
        .into_par_iter()
        .map(clip_record)
        .collect::<Result<_, _>>()?;
    let pos: HashMap<i64, usize> = clips.iter().enumerate().map(|(i, c)| (c.id, i)).collect();
    let events: Vec<EventRecord> = events
        .into_par_iter()
        .map(|e| {
            let &clip = pos
                .get(&e.clip_id)
                .ok_or_else(|| corrupt("events", e.id, "its clip is missing"))?;
            event_record(e, clip, clips[clip].clip.joints())
        })
        .collect::<Result<_, _>>()?;
    Ok(Index::build(clips, events))
}

fn clip_record(r: ClipRow) -> Result<ClipRecord, StoreError> {
    let bad = |m: &dyn std::fmt::Display| corrupt("clips", r.id, m);
    let skeleton: Skeleton = serde_json::from_str(&r.skeleton).map_err(|e| bad(&e))?;
    let motion = MotionType::parse(&r.motion).ok_or_else(|| bad(&"unknown motion type"))?;
    let (frames, joints) = (r.frame_count as usize, skeleton.len());
    let clip = Clip {
        frame_time: r.frame_time as f32,
        root_translation: codec::to_vec3s(&r.root_translation, frames).map_err(|e| bad(&e))?,
        rotations: codec::to_quats(&r.rotations, frames * joints).map_err(|e| bad(&e))?,
        translations: match &r.translations {
            Some(b) => Some(codec::to_vec3s(b, frames * joints).map_err(|e| bad(&e))?),
            None => None,
        },
        skeleton: Arc::new(skeleton),
    };
    Ok(ClipRecord {
        id: r.id,
        name: r.name,
        topology: r.topology,
        motion,
        clip: Arc::new(clip),
        mass: r.subject_mass as f32,
        height: r.subject_height as f32,
    })
}

fn event_record(r: EventRow, clip: usize, joints: usize) -> Result<EventRecord, StoreError> {
    let bad = |m: &str| corrupt("events", r.id, m);
    let key = SubsetKey {
        motion: MotionType::parse(&r.motion).ok_or_else(|| bad("unknown motion type"))?,
        exertion: Exertion::parse(&r.exertion).ok_or_else(|| bad("unknown exertion"))?,
        strength: Strength::parse(&r.strength).ok_or_else(|| bad("unknown strength"))?,
        direction: Direction::parse(&r.direction).ok_or_else(|| bad("unknown direction"))?,
    };
    let momenta = codec::to_vec3s(&r.momenta, r.samples as usize * joints)
        .map_err(|e| corrupt("events", r.id, e))?;
    Ok(EventRecord {
        id: r.id,
        clip,
        frame: r.frame as usize,
        key,
        force_heading: Vec3::new(r.force_x as f32, r.force_y as f32, r.force_z as f32),
        impulse: r.impulse as f32,
        labelled: r.labelled,
        group: r.grp,
        outcome: r.outcome.as_deref().and_then(crate::labels::Outcome::parse),
        momenta,
    })
}

/// Benchmark helper: copies every event `factor − 1` more times (same clip, frame and momenta;
/// group suffixed `#k`), in one transaction, to measure the index at `factor` × the events.
/// Returns the number of events afterwards. Not for real databases.
pub async fn replicate_events(pool: &SqlitePool, factor: usize) -> Result<i64, StoreError> {
    let mut tx = pool.begin().await?;
    let max: Option<i64> = sqlx::query_scalar("SELECT MAX(id) FROM events")
        .fetch_one(&mut *tx)
        .await?;
    for k in 1..factor {
        sqlx::query(
            "INSERT INTO events (clip_id, frame, motion, exertion, strength, direction, force_x,
                 force_y, force_z, duration, impulse, labelled, score, samples, momenta, grp,
                 outcome)
             SELECT clip_id, frame, motion, exertion, strength, direction, force_x, force_y,
                 force_z, duration, impulse, labelled, score, samples, momenta, grp || '#' || ?,
                 outcome
             FROM events WHERE id <= ?",
        )
        .bind(k as i64)
        .bind(max.unwrap_or(0))
        .execute(&mut *tx)
        .await?;
    }
    tx.commit().await?;
    Ok(sqlx::query_scalar("SELECT COUNT(*) FROM events")
        .fetch_one(pool)
        .await?)
}

/// Momentum samples of a clip as stored (heading frame, every `interval` s from t = 0):
/// (interval, joints, values `samples × joints`), for checks and tools.
pub async fn clip_momenta(
    pool: &SqlitePool,
    clip_id: i64,
) -> Result<(f32, usize, Vec<Vec3>), StoreError> {
    let (interval, samples, joints, blob): (f64, i64, i64, Vec<u8>) = sqlx::query_as(
        "SELECT interval, samples, joints, momenta FROM clip_momenta WHERE clip_id = ?",
    )
    .bind(clip_id)
    .fetch_one(pool)
    .await?;
    let values = codec::to_vec3s(&blob, (samples * joints) as usize)
        .map_err(|e| corrupt("clip_momenta", clip_id, e))?;
    Ok((interval as f32, joints as usize, values))
}
