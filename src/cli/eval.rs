//! `recoil eval [--db FILE] [--out docs/evaluation.md]`: leave-one-out evaluation of the engine
//! and its baselines over the database's labelled perturbation events.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Context as _;

use super::ingest::DEFAULT_DB;
use crate::engine::eval::{self, EvalOptions};
use crate::engine::{Engine, EngineConfig, IndexHandle};
use crate::store;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[arg(long, env = "RECOIL_DB", default_value = DEFAULT_DB)]
    pub db: PathBuf,
    /// Where to write the Markdown table (also printed).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write every query's outcome as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// At most this many queries, spread evenly over the labelled events (0 = all).
    #[arg(long, default_value_t = 0)]
    pub max_queries: usize,
    /// Seconds compared after the push.
    #[arg(long, default_value_t = 1.5)]
    pub window: f32,
    /// Name of the data set, for the report (default: the database's file name).
    #[arg(long)]
    pub dataset: Option<String>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.db.exists(),
        "database {} does not exist (build one with `recoil db build-sample`)",
        args.db.display()
    );
    let rt = tokio::runtime::Runtime::new()?;
    let index = rt.block_on(async {
        let pool = store::open(&args.db).await?;
        let index = store::load_index(&pool).await;
        pool.close().await;
        index
    })?;
    let labelled = index.events.iter().filter(|e| e.labelled).count();
    anyhow::ensure!(
        labelled > 0,
        "database {} has no labelled perturbation events to evaluate on",
        args.db.display()
    );
    eprintln!(
        "evaluating {labelled} labelled events of {} clips…",
        index.clips.len()
    );
    let engine = Engine::new(Arc::new(IndexHandle::new(index)), EngineConfig::default());
    let report = eval::evaluate(
        &engine,
        &EvalOptions {
            window: args.window,
            max_queries: args.max_queries,
            ..Default::default()
        },
    );
    let dataset = args
        .dataset
        .unwrap_or_else(|| format!("database {}", args.db.display()));
    let md = eval::to_markdown(&report, &dataset);
    print!("{md}");
    if let Some(out) = &args.out {
        if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        std::fs::write(out, &md).with_context(|| format!("writing {}", out.display()))?;
    }
    if let Some(j) = &args.json {
        std::fs::write(j, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", j.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}
