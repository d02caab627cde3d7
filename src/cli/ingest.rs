//! `recoil ingest PATH... [--manifest FILE] [--db FILE] [--replace] [--batch N]`

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Context as _;
use indicatif::{ProgressBar, ProgressStyle};

use crate::mocap::manifest::Manifest;
use crate::store::ingest::{FileOutcome, IngestOptions, IngestReport, Progress};
use crate::store::{self, ingest::collect_files};

/// Default database file.
pub const DEFAULT_DB: &str = "recoil.db";

#[derive(Debug, clap::Args)]
pub struct Args {
    /// BVH files and directories (searched recursively for .bvh and .bvh.gz). With --manifest
    /// and no path, the manifest's clips.
    pub paths: Vec<PathBuf>,
    /// Labels and load options (see mocap::manifest).
    #[arg(long)]
    pub manifest: Option<PathBuf>,
    /// Folder the manifest's clip paths are relative to (default: the manifest's `root`, else
    /// its own folder).
    #[arg(long, requires = "manifest")]
    pub root: Option<PathBuf>,
    /// The database file (created if missing).
    #[arg(long, env = "RECOIL_DB", default_value = DEFAULT_DB)]
    pub db: PathBuf,
    /// Re-process files already stored, replacing their rows.
    #[arg(long)]
    pub replace: bool,
    /// Files per transaction.
    #[arg(long, default_value_t = 16)]
    pub batch: usize,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let manifest = match &args.manifest {
        Some(p) => {
            let mut m = Manifest::load(p)?;
            if let Some(r) = &args.root {
                m.root = Some(r.clone());
            }
            Some(m)
        }
        None => None,
    };
    if let Some(m) = &manifest {
        store::ingest::check_manifest(m)?; // before the database file is even created
    }
    let files = match (&manifest, args.paths.is_empty()) {
        (Some(m), true) => store::ingest::manifest_files(m),
        (None, true) => {
            anyhow::bail!("nothing to ingest: give BVH files or folders, or --manifest")
        }
        _ => collect_files(&args.paths)?,
    };
    let opts = IngestOptions {
        manifest,
        replace: args.replace,
        batch_size: args.batch.max(1),
        ..Default::default()
    };
    let rt = tokio::runtime::Runtime::new()?;
    let report = rt
        .block_on(async {
            let pool = store::open(&args.db).await?;
            let bar = Arc::new(Bar::new(files.len()));
            let r = store::ingest(&pool, &files, &opts, bar.clone()).await;
            bar.0.finish_and_clear();
            pool.close().await;
            anyhow::Ok(r?)
        })
        .with_context(|| format!("ingest into {}", args.db.display()))?;
    print_report(&report, &args.db, args.json)?;
    Ok(if report.ok() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// Prints the failures (stderr) and the summary (stdout).
pub fn print_report(r: &IngestReport, db: &Path, json: bool) -> anyhow::Result<()> {
    for (_, why) in &r.failed {
        eprintln!("error: {why}");
    }
    if json {
        println!("{}", serde_json::to_string_pretty(r)?);
        return Ok(());
    }
    println!(
        "{}: {} files: {} ingested ({} replaced), {} unchanged, {} duplicates, {} failed; \
         {} frames, {} events in {} batches, {:.2} s ({:.0} frames/s)",
        db.display(),
        r.files,
        r.ingested,
        r.replaced,
        r.unchanged,
        r.duplicates,
        r.failed.len(),
        r.frames,
        r.events,
        r.batches,
        r.elapsed.as_secs_f64(),
        r.frames_per_second()
    );
    Ok(())
}

/// An indicatif bar on stderr (hidden when stderr is not a terminal); batch commits logged.
pub struct Bar(pub ProgressBar);

impl Bar {
    pub fn new(files: usize) -> Self {
        let b = ProgressBar::new(files as u64);
        b.set_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} files {msg} [{elapsed}]")
                .expect("valid template"),
        );
        Self(b)
    }
}

impl Progress for Bar {
    fn start(&self, files: usize) {
        self.0.set_length(files as u64);
        self.0.set_position(0);
    }
    fn file_done(&self, path: &Path, outcome: &FileOutcome) {
        self.0.inc(1);
        if let FileOutcome::Failed(_) = outcome {
            tracing::debug!(path = %path.display(), "failed");
        }
        self.0.set_message(
            path.file_name()
                .map_or(String::new(), |n| n.to_string_lossy().into_owned()),
        );
    }
    fn batch_committed(&self, index: usize, clips: usize) {
        tracing::info!(batch = index, clips, "batch committed");
    }
}
