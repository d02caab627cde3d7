//! `recoil ingest` as a library call: files (+ manifest) in, one transaction per batch out.
//!
//! A producer on a blocking thread reads, hashes, parses and analyses each batch with rayon;
//! the async side writes batches as they come (so parsing batch k+1 overlaps writing batch k).
//! A file already stored (same sha256) is left alone unless `replace`; a file whose content
//! changed since it was stored (same path, other sha256) replaces its old rows; a bad file is reported
//! and skipped; a SQL failure stops the run, leaving every earlier batch committed.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use rayon::prelude::*;
use sqlx::SqlitePool;

use super::StoreError;
use super::detect::{Analysis, Detector};
use super::prepare::{content_hash, prepare};
use super::write::{ClipRows, stall_batch, write_batch};
use crate::mocap::manifest::{ClipEntry, Manifest};

/// How to ingest.
#[derive(Clone)]
pub struct IngestOptions {
    /// Labels and load options; files it does not list are analysed by `detector`.
    pub manifest: Option<Manifest>,
    /// Re-process files already stored (same content hash), replacing their rows.
    pub replace: bool,
    /// Files per transaction (≥ 1).
    pub batch_size: usize,
    /// Fills in what the manifest leaves out (motion type, pushes).
    pub detector: Arc<dyn Detector>,
}

impl Default for IngestOptions {
    fn default() -> Self {
        Self {
            manifest: None,
            replace: false,
            batch_size: 16,
            detector: Arc::new(Analysis),
        }
    }
}

/// What happened to one file.
#[derive(Clone, Debug, PartialEq)]
pub enum FileOutcome {
    Ingested {
        frames: usize,
        events: usize,
    },
    /// Already in the database (same content hash); nothing written.
    Unchanged,
    /// Same content as another file of this run.
    Duplicate,
    /// Not ingested: the reason, naming the file (and line).
    Failed(String),
}

/// Progress callbacks (called from worker threads).
pub trait Progress: Send + Sync {
    fn start(&self, _files: usize) {}
    fn file_done(&self, _path: &Path, _outcome: &FileOutcome) {}
    /// Batch `index` (1-based) committed with `clips` new clips.
    fn batch_committed(&self, _index: usize, _clips: usize) {}
}

/// Progress that reports nothing.
pub struct NoProgress;
impl Progress for NoProgress {}

/// The summary of a run.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct IngestReport {
    pub files: usize,
    /// Clips written (new or replaced).
    pub ingested: usize,
    /// Of those, clips that replaced a stored version.
    pub replaced: usize,
    pub unchanged: usize,
    pub duplicates: usize,
    /// (file, reason) for every file skipped because of an error.
    pub failed: Vec<(PathBuf, String)>,
    /// Frames and events written.
    pub frames: u64,
    pub events: u64,
    pub batches: usize,
    pub elapsed: Duration,
}

impl IngestReport {
    /// True when no file failed.
    pub fn ok(&self) -> bool {
        self.failed.is_empty()
    }
    /// Frames written per second of wall time, end to end.
    pub fn frames_per_second(&self) -> f64 {
        self.frames as f64 / self.elapsed.as_secs_f64().max(1e-9)
    }
}

/// The BVH files under `paths`: files as given, directories searched recursively for `.bvh`
/// and `.bvh.gz`; sorted, without repeats. A path that does not exist is an error.
pub fn collect_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>, StoreError> {
    let mut out = Vec::new();
    for p in paths {
        let meta = std::fs::metadata(p).map_err(|source| StoreError::Io {
            path: p.clone(),
            source,
        })?;
        if meta.is_dir() {
            walk(p, &mut out)?;
        } else {
            out.push(p.clone());
        }
    }
    out.sort();
    out.dedup();
    Ok(out)
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), StoreError> {
    let io = |source| StoreError::Io {
        path: dir.into(),
        source,
    };
    for e in std::fs::read_dir(dir).map_err(io)? {
        let p = e.map_err(io)?.path();
        if p.is_dir() {
            walk(&p, out)?;
        } else if is_bvh(&p) {
            out.push(p);
        }
    }
    Ok(())
}

fn is_bvh(p: &Path) -> bool {
    let n = p.to_string_lossy().to_ascii_lowercase();
    n.ends_with(".bvh") || n.ends_with(".bvh.gz")
}

/// Checks that every clip a manifest lists exists; the error names the manifest entry.
pub fn check_manifest(m: &Manifest) -> Result<(), StoreError> {
    let missing: Vec<String> = m
        .clips
        .iter()
        .enumerate()
        .filter(|(_, c)| !m.resolve(c).is_file())
        .map(|(i, c)| {
            format!(
                "clip {i} `{}` ({})",
                c.path.display(),
                m.resolve(c).display()
            )
        })
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    Err(StoreError::Manifest(format!(
        "manifest names {} file(s) that do not exist: {}",
        missing.len(),
        missing.join("; ")
    )))
}

/// The files a manifest lists, resolved.
pub fn manifest_files(m: &Manifest) -> Vec<PathBuf> {
    m.clips.iter().map(|c| m.resolve(c)).collect()
}

/// Looks up manifest entries by canonical path (then by file name), built once per run.
struct Entries<'a> {
    by_path: HashMap<PathBuf, &'a ClipEntry>,
    by_name: HashMap<std::ffi::OsString, &'a ClipEntry>,
}

impl<'a> Entries<'a> {
    fn new(m: &'a Manifest) -> Self {
        let mut by_path = HashMap::new();
        let mut by_name = HashMap::new();
        for c in &m.clips {
            let p = m.resolve(c);
            by_path.entry(canon(&p)).or_insert(c);
            if let Some(n) = c.path.file_name() {
                by_name.entry(n.to_os_string()).or_insert(c);
            }
        }
        Self { by_path, by_name }
    }
    fn get(&self, file: &Path) -> Option<&'a ClipEntry> {
        self.by_path
            .get(&canon(file))
            .or_else(|| self.by_name.get(file.file_name()?))
            .copied()
    }
}

fn canon(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf())
}

/// Ingests `files` (see [`collect_files`]). Errors only for what stops the whole run (the
/// database, a missing manifest file); bad files land in [`IngestReport::failed`].
pub async fn ingest(
    pool: &SqlitePool,
    files: &[PathBuf],
    opts: &IngestOptions,
    progress: Arc<dyn Progress>,
) -> Result<IngestReport, StoreError> {
    let start = Instant::now();
    if let Some(m) = &opts.manifest {
        check_manifest(m)?;
    }
    let known: HashSet<String> = sqlx::query_scalar("SELECT content_hash FROM clips")
        .fetch_all(pool)
        .await?
        .into_iter()
        .collect();
    progress.start(files.len());
    let mut report = IngestReport {
        files: files.len(),
        ..Default::default()
    };
    let (tx, mut rx) =
        tokio::sync::mpsc::channel::<Vec<(PathBuf, Result<ClipRows, FileOutcome>)>>(1);
    let producer = {
        let (files, opts, progress) = (files.to_vec(), opts.clone(), progress.clone());
        tokio::task::spawn_blocking(move || produce(&files, &opts, known, &*progress, tx))
    };
    let stall = stall_batch();
    let mut batch_no = 0;
    while let Some(batch) = rx.recv().await {
        batch_no += 1;
        let mut rows = Vec::new();
        for (path, r) in batch {
            match r {
                Ok(r) => rows.push(r),
                Err(FileOutcome::Unchanged) => report.unchanged += 1,
                Err(FileOutcome::Duplicate) => report.duplicates += 1,
                Err(FileOutcome::Failed(msg)) => report.failed.push((path, msg)),
                Err(FileOutcome::Ingested { .. }) => unreachable!("producer sends rows"),
            }
        }
        if rows.is_empty() {
            continue;
        }
        let written = write_batch(pool, &rows, opts.replace, stall == Some(batch_no)).await?;
        report.batches += 1;
        report.ingested += written.clips;
        report.replaced += written.replaced;
        for r in &rows {
            report.frames += r.meta.clip.frames() as u64;
            report.events += r.meta.events.len() as u64;
        }
        progress.batch_committed(batch_no, written.clips);
    }
    producer
        .await
        .map_err(|e| StoreError::Task(e.to_string()))?;
    report.elapsed = start.elapsed();
    Ok(report)
}

type Batch = Vec<(PathBuf, Result<ClipRows, FileOutcome>)>;

/// The CPU side: per batch, hash in parallel, drop what is stored or repeated, parse and
/// analyse the rest in parallel, send it to the writer.
fn produce(
    files: &[PathBuf],
    opts: &IngestOptions,
    stored: HashSet<String>,
    progress: &dyn Progress,
    tx: tokio::sync::mpsc::Sender<Batch>,
) {
    let entries = opts.manifest.as_ref().map(Entries::new);
    let mut seen = HashSet::new();
    for chunk in files.chunks(opts.batch_size.max(1)) {
        let read: Vec<(PathBuf, Result<(Vec<u8>, String), String>)> = chunk
            .par_iter()
            .map(|p| {
                let r = std::fs::read(p)
                    .map(|b| {
                        let h = content_hash(&b);
                        (b, h)
                    })
                    .map_err(|e| format!("{}: {e}", p.display()));
                (p.clone(), r)
            })
            .collect();
        // Sequential so a content repeated inside one batch is caught too.
        let todo: Vec<(PathBuf, Result<(Vec<u8>, String), FileOutcome>)> = read
            .into_iter()
            .map(|(p, r)| {
                let r = match r {
                    Err(m) => Err(FileOutcome::Failed(m)),
                    Ok((_, h)) if !seen.insert(h.clone()) => Err(FileOutcome::Duplicate),
                    Ok((_, h)) if stored.contains(&h) && !opts.replace => {
                        Err(FileOutcome::Unchanged)
                    }
                    Ok(bh) => Ok(bh),
                };
                (p, r)
            })
            .collect();
        let batch: Batch = todo
            .into_par_iter()
            .map(|(p, r)| {
                let r = r.and_then(|(bytes, hash)| {
                    let entry = entries.as_ref().and_then(|e| e.get(&p));
                    prepare(
                        &p,
                        &bytes,
                        hash,
                        opts.manifest.as_ref(),
                        entry,
                        &*opts.detector,
                    )
                    .map(ClipRows::encode)
                    .map_err(FileOutcome::Failed)
                });
                let outcome = match &r {
                    Ok(c) => FileOutcome::Ingested {
                        frames: c.meta.clip.frames(),
                        events: c.meta.events.len(),
                    },
                    Err(o) => o.clone(),
                };
                progress.file_done(&p, &outcome);
                (p, r)
            })
            .collect();
        if tx.blocking_send(batch).is_err() {
            return; // the writer stopped (a database error): nothing more to do
        }
    }
}
