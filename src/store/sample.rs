//! The sample database: the shared real captures plus the simulated labelled set, in one call.
//! `recoil db build-sample` runs it; the server's embedded default calls [`build`].
//!
//! Real captures: every BVH under the mocap folder, with `config/mocap-sample.toml` (embedded at
//! build time, so the server needs no config file); what it leaves out (some motion types, every
//! push) comes from the analysis detector.
//! Simulated set: the output manifest of `recoil simulate-pushes --preset sample`, given as
//! [`SampleOptions::sim_manifest`]. `recoil db build-sample` runs the simulation first (the
//! simulation lives in the CLI layer, `cli::simulate`); a library caller without a manifest
//! gets the real captures only.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::ingest::{IngestOptions, IngestReport, Progress, ingest};
use super::{DbStats, StoreError, open, stats};
use crate::mocap::manifest::Manifest;

/// The manifest of the shared captures (`config/mocap-sample.toml`; paths relative to the
/// mocap folder).
pub const SAMPLE_MANIFEST: &str = include_str!("../../config/mocap-sample.toml");

/// What to build.
#[derive(Clone, Debug)]
pub struct SampleOptions {
    /// The shared captures (`mocap::data_dir()`).
    pub mocap_dir: PathBuf,
    pub db_path: PathBuf,
    /// Output manifest of `recoil simulate-pushes --preset sample`, when already produced.
    pub sim_manifest: Option<PathBuf>,
    /// Where the simulation wrote (or is to write) its clips; informational.
    pub work_dir: Option<PathBuf>,
    pub batch_size: usize,
}

impl SampleOptions {
    /// The shared captures in `mocap_dir` into `db_path`, batches of 16, no simulated set given.
    pub fn new(mocap_dir: impl Into<PathBuf>, db_path: impl Into<PathBuf>) -> Self {
        Self {
            mocap_dir: mocap_dir.into(),
            db_path: db_path.into(),
            sim_manifest: None,
            work_dir: None,
            batch_size: 16,
        }
    }
}

/// What was built.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SampleStats {
    pub real: IngestReport,
    /// `None` when no simulated set was available (see the module doc).
    pub simulated: Option<IngestReport>,
    pub db: DbStats,
}

/// The sample manifest rooted at `mocap_dir`.
pub fn sample_manifest(mocap_dir: &Path) -> Result<Manifest, StoreError> {
    let mut m = Manifest::from_toml(SAMPLE_MANIFEST)
        .map_err(|e| StoreError::Manifest(format!("embedded sample manifest: {e}")))?;
    m.root = Some(mocap_dir.to_path_buf());
    Ok(m)
}

/// The entries of the sample manifest that go into the database: not held out (evaluation
/// families) and present on disk. A capture missing from the folder is left out with a
/// warning, so a partial copy of the shared captures still builds.
pub fn ingestable(mut m: Manifest) -> Manifest {
    let root = m.clone();
    m.clips.retain(|e| {
        let present = root.resolve(e).is_file();
        if !present && !e.held_out {
            tracing::warn!(path = %e.path.display(), "sample capture missing; left out");
        }
        present && !e.held_out
    });
    m
}

/// The simulated labelled set's manifest, when one was given.
pub fn simulated_set(opts: &SampleOptions) -> Result<Option<Manifest>, StoreError> {
    match &opts.sim_manifest {
        Some(p) => Manifest::load(p)
            .map(Some)
            .map_err(|e| StoreError::Manifest(e.to_string())),
        None => Ok(None),
    }
}

/// Builds (or tops up: ingest is idempotent) the sample database.
pub async fn build(
    opts: &SampleOptions,
    progress: Arc<dyn Progress>,
) -> Result<SampleStats, StoreError> {
    let pool = open(&opts.db_path).await?;
    let manifest = ingestable(sample_manifest(&opts.mocap_dir)?);
    let files = super::ingest::manifest_files(&manifest);
    let base = IngestOptions {
        manifest: Some(manifest),
        batch_size: opts.batch_size,
        ..Default::default()
    };
    let real = ingest(&pool, &files, &base, progress.clone()).await?;
    let simulated = match simulated_set(opts)? {
        Some(m) => {
            let files = super::ingest::manifest_files(&m);
            let o = IngestOptions {
                manifest: Some(m),
                ..base
            };
            Some(ingest(&pool, &files, &o, progress).await?)
        }
        None => None,
    };
    let db = stats(&pool).await?;
    pool.close().await;
    Ok(SampleStats {
        real,
        simulated,
        db,
    })
}
