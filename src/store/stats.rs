//! `recoil db stats`: what a database holds, by the paper's two-level organisation.

use serde::Serialize;
use sqlx::SqlitePool;

use super::StoreError;

/// Clips of one motion type.
#[derive(Clone, Debug, PartialEq, Serialize, sqlx::FromRow)]
pub struct MotionCount {
    pub motion: String,
    pub clips: i64,
    pub frames: i64,
    /// Clips whose motion type came from a manifest (the rest were detected).
    pub labelled: i64,
}

/// One subset: motion type × exertion joint × strength × direction, within a skeleton topology.
#[derive(Clone, Debug, PartialEq, Serialize, sqlx::FromRow)]
pub struct SubsetCount {
    pub topology: String,
    pub motion: String,
    pub exertion: String,
    pub strength: String,
    pub direction: String,
    pub events: i64,
    /// Events labelled by a manifest (the rest were detected).
    pub labelled: i64,
    pub clips: i64,
}

/// One skeleton topology.
#[derive(Clone, Debug, PartialEq, Serialize, sqlx::FromRow)]
pub struct SkeletonCount {
    pub topology: String,
    pub joints: i64,
    pub root: String,
    pub clips: i64,
}

/// The whole summary.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DbStats {
    pub clips: i64,
    pub frames: i64,
    pub events: i64,
    pub motion_types: Vec<MotionCount>,
    pub skeletons: Vec<SkeletonCount>,
    pub subsets: Vec<SubsetCount>,
    /// Applied schema version (latest migration).
    pub schema_version: i64,
}

/// Summarises a database.
pub async fn stats(pool: &SqlitePool) -> Result<DbStats, StoreError> {
    let (clips, frames): (i64, i64) =
        sqlx::query_as("SELECT COUNT(*), COALESCE(SUM(frame_count), 0) FROM clips")
            .fetch_one(pool)
            .await?;
    let events: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM events")
        .fetch_one(pool)
        .await?;
    let motion_types = sqlx::query_as(
        "SELECT motion, COUNT(*) AS clips, SUM(frame_count) AS frames,
                SUM(motion_labelled) AS labelled
         FROM clips GROUP BY motion ORDER BY motion",
    )
    .fetch_all(pool)
    .await?;
    let skeletons = sqlx::query_as(
        "SELECT k.topology, k.joint_count AS joints, json_extract(k.joint_names, '$[0]') AS root,
                COUNT(c.id) AS clips
         FROM skeleton_kinds k LEFT JOIN clips c ON c.skeleton_kind = k.id
         GROUP BY k.id ORDER BY clips DESC, k.topology",
    )
    .fetch_all(pool)
    .await?;
    let subsets = sqlx::query_as(
        "SELECT k.topology, e.motion, e.exertion, e.strength, e.direction, COUNT(*) AS events,
                SUM(e.labelled) AS labelled, COUNT(DISTINCT e.clip_id) AS clips
         FROM events e JOIN clips c ON c.id = e.clip_id
         JOIN skeleton_kinds k ON k.id = c.skeleton_kind
         GROUP BY k.topology, e.motion, e.exertion, e.strength, e.direction
         ORDER BY k.topology, e.motion, e.exertion, e.strength, e.direction",
    )
    .fetch_all(pool)
    .await?;
    let schema_version: i64 =
        sqlx::query_scalar("SELECT COALESCE(MAX(version), 0) FROM _sqlx_migrations WHERE success")
            .fetch_one(pool)
            .await?;
    Ok(DbStats {
        clips,
        frames,
        events,
        motion_types,
        skeletons,
        subsets,
        schema_version,
    })
}

impl DbStats {
    /// Human-readable text.
    pub fn to_text(&self) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{} clips, {} frames, {} events (schema v{})",
            self.clips, self.frames, self.events, self.schema_version
        );
        let _ = writeln!(s, "motion types:");
        for m in &self.motion_types {
            let _ = writeln!(
                s,
                "  {:<5} {:>5} clips {:>8} frames ({} labelled, {} detected)",
                m.motion,
                m.clips,
                m.frames,
                m.labelled,
                m.clips - m.labelled
            );
        }
        let _ = writeln!(s, "skeleton kinds:");
        for k in &self.skeletons {
            let _ = writeln!(
                s,
                "  {} {:>3} joints, root {:<6} {:>5} clips",
                k.topology, k.joints, k.root, k.clips
            );
        }
        let _ = writeln!(s, "subsets ({}):", self.subsets.len());
        for x in &self.subsets {
            let _ = writeln!(
                s,
                "  {} {}/{}/{}/{}: {} events ({} labelled) from {} clips",
                &x.topology[..8.min(x.topology.len())],
                x.motion,
                x.exertion,
                x.strength,
                x.direction,
                x.events,
                x.labelled,
                x.clips
            );
        }
        s
    }
}
