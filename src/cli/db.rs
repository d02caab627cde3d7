//! `recoil db stats [--db FILE] [--json]`,
//! `recoil db build-sample [--mocap-dir DIR] [--db FILE] [--sim-manifest FILE | --no-sim]` and
//! `recoil db snapshot [--db FILE] --out FILE` (a consistent copy + `FILE.sha256`)

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Context as _;

use super::ingest::{Bar, DEFAULT_DB, print_report};
use crate::store::{self, sample::SampleOptions};

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub command: DbCommand,
}

#[derive(Debug, clap::Subcommand)]
pub enum DbCommand {
    /// Clips per motion type, subsets and their sizes, skeleton kinds, total frames.
    Stats {
        #[arg(long, env = "RECOIL_DB", default_value = DEFAULT_DB)]
        db: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// A consistent copy of the database (VACUUM INTO) as one file, its sha256 printed and
    /// written beside it as FILE.sha256 (sha256sum's format): the artifact replicas fetch.
    Snapshot {
        #[arg(long, env = "RECOIL_DB", default_value = DEFAULT_DB)]
        db: PathBuf,
        /// The snapshot file to write (must not exist).
        #[arg(long)]
        out: PathBuf,
    },
    /// Builds the sample database: the shared captures + the simulated labelled set.
    BuildSample {
        /// The shared captures (default: RECOIL_MOCAP_DIR, ../shared/mocap or ./data).
        #[arg(long)]
        mocap_dir: Option<PathBuf>,
        #[arg(long, env = "RECOIL_DB", default_value = DEFAULT_DB)]
        db: PathBuf,
        /// Manifest written by `recoil simulate-pushes --preset sample`, if already run; without
        /// it the simulation runs first (into --sim-dir).
        #[arg(long, conflicts_with = "no_sim")]
        sim_manifest: Option<PathBuf>,
        /// Where the simulation writes its windows and manifest (default: `<db>.sim/`).
        #[arg(long)]
        sim_dir: Option<PathBuf>,
        /// Seed of the simulation plan.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Real captures only: no simulated labelled set.
        #[arg(long)]
        no_sim: bool,
        #[arg(long, default_value_t = 16)]
        batch: usize,
    },
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let rt = tokio::runtime::Runtime::new()?;
    match args.command {
        DbCommand::Stats { db, json } => {
            anyhow::ensure!(db.exists(), "database {} does not exist", db.display());
            let s = rt.block_on(async {
                let pool = store::open(&db).await?;
                let s = store::stats(&pool).await;
                pool.close().await;
                s
            })?;
            if json {
                println!("{}", serde_json::to_string_pretty(&s)?);
            } else {
                print!("{}", s.to_text());
            }
            Ok(ExitCode::SUCCESS)
        }
        DbCommand::Snapshot { db, out } => {
            anyhow::ensure!(db.exists(), "database {} does not exist", db.display());
            let hash = rt.block_on(async {
                let pool = store::open(&db).await?;
                let h = store::snapshot::snapshot(&pool, &out).await;
                pool.close().await;
                h
            })?;
            println!("{hash}  {}", out.display());
            eprintln!(
                "wrote {} and {}",
                out.display(),
                store::snapshot::sidecar(&out).display()
            );
            Ok(ExitCode::SUCCESS)
        }
        DbCommand::BuildSample {
            mocap_dir,
            db,
            sim_manifest,
            sim_dir,
            seed,
            no_sim,
            batch,
        } => {
            let mocap_dir = mocap_dir
                .or_else(crate::mocap::data_dir)
                .context("no mocap folder: pass --mocap-dir or set RECOIL_MOCAP_DIR")?;
            let sim_dir = sim_dir.unwrap_or_else(|| PathBuf::from(format!("{}.sim", db.display())));
            let sim_manifest = match (sim_manifest, no_sim) {
                (Some(m), _) => Some(m),
                (None, true) => None,
                (None, false) => Some(simulate_sample(&mocap_dir, &sim_dir, seed)?),
            };
            let opts = SampleOptions {
                mocap_dir,
                db_path: db.clone(),
                sim_manifest,
                work_dir: Some(sim_dir),
                batch_size: batch.max(1),
            };
            let bar = Arc::new(Bar::new(0));
            let s = rt.block_on(store::sample::build(&opts, bar.clone()))?;
            bar.0.finish_and_clear();
            print_report(&s.real, &db, false)?;
            match &s.simulated {
                Some(r) => print_report(r, &db, false)?,
                None => eprintln!("note: no simulated set (--no-sim)"),
            }
            print!("{}", s.db.to_text());
            let ok = s.real.ok() && s.simulated.as_ref().is_none_or(|r| r.ok());
            Ok(if ok {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            })
        }
    }
}

/// Runs `recoil simulate-pushes --preset sample` on the shared captures (base clips from the
/// embedded `config/mocap-sample.toml`) into `out`; returns its manifest.
pub fn simulate_sample(mocap_dir: &Path, out: &Path, seed: u64) -> anyhow::Result<PathBuf> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let bases = out.join("base-clips.toml");
    std::fs::write(&bases, store::sample::SAMPLE_MANIFEST)
        .with_context(|| format!("writing {}", bases.display()))?;
    eprintln!("simulating the sample pushes into {}", out.display());
    let code = super::simulate::run(super::simulate::Args {
        input: mocap_dir.to_path_buf(),
        out: out.to_path_buf(),
        manifest: bases,
        preset: super::simulate::PresetArg::Sample,
        seed,
        side_by_side: false,
        plot: false,
        physical: true,
        limit: 0,
    })?;
    anyhow::ensure!(code == ExitCode::SUCCESS, "simulate-pushes failed");
    Ok(out.join("manifest.toml"))
}
