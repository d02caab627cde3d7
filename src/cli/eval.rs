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

/// Everything from this line on in an existing `--out` file is kept when it is rewritten.
pub const NOTES_MARKER: &str = "<!-- notes: kept by recoil eval -->";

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
    /// Seconds of streamed pose history each query gets before its push (at most; less where
    /// the clip has less).
    #[arg(long, default_value_t = EvalOptions::default().history)]
    pub history: f32,
    /// Name of the data set, for the report (default: the database's file name).
    #[arg(long)]
    pub dataset: Option<String>,
    /// Override the pose-term weight of "ours" (engine.retrieval.pose_weight, per m²).
    #[arg(long)]
    pub pose_weight: Option<f32>,
    /// Override the balance-term weight of "ours" (engine.retrieval.balance_weight).
    #[arg(long)]
    pub balance_weight: Option<f32>,
    /// Override the neighbour-strength cost of "ours" (engine.retrieval.neighbour_cost; a
    /// negative value searches the located subset only).
    #[arg(long, allow_negative_numbers = true)]
    pub neighbour_cost: Option<f32>,
    /// Override the number of pose neighbours voting the motion type (0: the classifier).
    #[arg(long)]
    pub motion_neighbours: Option<usize>,
    /// Override the least and most gain of a layered reaction (engine.blend.reaction_gain;
    /// `1,1` layers every reaction at its captured size).
    #[arg(long, value_delimiter = ',', value_name = "LO,HI")]
    pub reaction_gain: Option<Vec<f32>>,
    /// Override the foot-contact agreement at which a layered reaction's legs get none and all
    /// of its offsets (engine.blend.leg_agreement; `0,0` layers the legs like the rest of the
    /// body, `1.01,1.01` never).
    #[arg(long, value_delimiter = ',', value_name = "LO,HI")]
    pub leg_agreement: Option<Vec<f32>>,
    /// Leave a layered continuation's feet where the reaction and the steering put them
    /// (engine.blend.plant_feet = false).
    #[arg(long)]
    pub no_plant_feet: bool,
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
        "evaluating {labelled} labelled events of {} clips ({} with an unperturbed twin)…",
        index.clips.len(),
        index.twins.iter().filter(|t| t.is_some()).count()
    );
    let mut config = EngineConfig::default();
    if let Some(w) = args.pose_weight {
        config.retrieval.pose_weight = w;
    }
    if let Some(w) = args.balance_weight {
        config.retrieval.balance_weight = w;
    }
    if let Some(c) = args.neighbour_cost {
        config.retrieval.neighbour_cost = (c >= 0.0).then_some(c);
    }
    if let Some(k) = args.motion_neighbours {
        config.motion_neighbours = k;
    }
    if let Some(g) = args.reaction_gain.as_deref() {
        anyhow::ensure!(
            g.len() == 2 && g.iter().all(|x| x.is_finite() && *x >= 0.0) && g[0] <= g[1],
            "--reaction-gain takes LO,HI with 0 ≤ LO ≤ HI, not {g:?}"
        );
        config.blend.reaction_gain = [g[0], g[1]];
    }
    if let Some(a) = args.leg_agreement.as_deref() {
        anyhow::ensure!(
            a.len() == 2 && a.iter().all(|x| x.is_finite()) && a[0] <= a[1],
            "--leg-agreement takes LO,HI with LO ≤ HI, not {a:?}"
        );
        config.blend.leg_agreement = [a[0], a[1]];
    }
    if args.no_plant_feet {
        config.blend.plant_feet = false;
    }
    let engine = Engine::new(Arc::new(IndexHandle::new(index)), config);
    let report = eval::evaluate(
        &engine,
        &EvalOptions {
            window: args.window,
            max_queries: args.max_queries,
            history: args.history,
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
        // Hand-written notes below the marker survive a regeneration.
        let notes = std::fs::read_to_string(out)
            .ok()
            .and_then(|old| old.find(NOTES_MARKER).map(|i| old[i..].to_string()));
        let doc = match notes {
            Some(n) => format!("{md}\n{n}"),
            None => md.clone(),
        };
        std::fs::write(out, doc).with_context(|| format!("writing {}", out.display()))?;
    }
    if let Some(j) = &args.json {
        std::fs::write(j, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", j.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}
