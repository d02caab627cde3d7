//! Reloading the database while serving: the file at `data.database` is hashed (and checked
//! against `FILE.sha256` beside it, when there is one), loaded into a new index and engine, and
//! swapped in atomically. Sessions already open keep the snapshot they opened on until they
//! end; new sessions and listing calls see the new one at once. A file that does not load (or
//! does not match its hash) is refused and the old snapshot goes on serving.
//!
//! The operator's part: put the new file in place atomically (write it beside, then rename it
//! over `data.database`), then send SIGHUP or `POST /admin/reload`.

use std::path::Path;
use std::sync::Arc;

use anyhow::{Context as _, bail};
use serde::Serialize;

use super::{Shared, Snapshot, telemetry};
use crate::engine::Engine;
use crate::engine::index::IndexHandle;
use crate::store;

/// What a reload did.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Reloaded {
    /// The hash now served.
    pub sha256: String,
    /// The hash served before.
    pub previous: String,
    /// False when the file was the one already served (nothing swapped).
    pub changed: bool,
    pub clips: usize,
    pub events: usize,
}

/// The sha256 of `file`, checked against `FILE.sha256` when that exists.
pub async fn verified_sha256(file: &Path) -> anyhow::Result<String> {
    let f = file.to_path_buf();
    let (hash, recorded) = tokio::task::spawn_blocking(move || {
        anyhow::Ok((
            store::snapshot::file_sha256(&f).with_context(|| format!("reading {}", f.display()))?,
            store::snapshot::recorded_sha256(&f)?,
        ))
    })
    .await
    .context("hashing task failed")??;
    if let Some(r) = recorded
        && r != hash
    {
        bail!(
            "{} has sha256 {hash} but {} says {r}: refusing it",
            file.display(),
            store::snapshot::sidecar(file).display()
        );
    }
    Ok(hash)
}

/// Reloads `shared.database`; see the module documentation.
pub async fn reload(shared: &Arc<Shared>) -> anyhow::Result<Reloaded> {
    let _one = shared.reloading.lock().await;
    let r = reload_locked(shared).await;
    let outcome = match &r {
        Ok(r) if r.changed => "ok",
        Ok(_) => "unchanged",
        Err(e) => {
            tracing::warn!(error = %format!("{e:#}"), "reload refused; the old snapshot goes on");
            "error"
        }
    };
    metrics::counter!("recoil_snapshot_reloads_total", "outcome" => outcome).increment(1);
    r
}

async fn reload_locked(shared: &Arc<Shared>) -> anyhow::Result<Reloaded> {
    let path = &shared.database;
    let old = shared.snapshot();
    anyhow::ensure!(path.exists(), "database {} does not exist", path.display());
    let sha256 = verified_sha256(path).await?;
    if sha256 == old.sha256 {
        let index = old.index();
        return Ok(Reloaded {
            previous: sha256.clone(),
            sha256,
            changed: false,
            clips: index.clips.len(),
            events: index.events.len(),
        });
    }
    let pool = store::open(path).await?;
    let index = store::load_index(&pool).await;
    pool.close().await;
    let index = index.with_context(|| format!("loading {}", path.display()))?;
    anyhow::ensure!(
        !index.clips.is_empty(),
        "database {} holds no clips",
        path.display()
    );
    let (clips, events) = (index.clips.len(), index.events.len());
    // The pooled subsets off the reactor (the snapshot would build them here otherwise).
    let config = shared.engine_config.clone();
    let index = tokio::task::spawn_blocking(move || {
        super::build_pooled_if_searched(&config, &index);
        index
    })
    .await?;
    let engine = Arc::new(Engine::new(
        Arc::new(IndexHandle::new(index)),
        shared.engine_config.clone(),
    ));
    shared
        .current
        .store(Arc::new(Snapshot::new(engine, sha256.clone())));
    telemetry::snapshot_loaded(Some(&old.sha256), &sha256);
    tracing::info!(%sha256, previous = %old.sha256, clips, events, "database snapshot reloaded");
    Ok(Reloaded {
        sha256,
        previous: old.sha256.clone(),
        changed: true,
        clips,
        events,
    })
}
