//! `recoil db stats [--db FILE] [--json]` and `recoil db build-sample [--mocap-dir DIR] [--db FILE]`

use std::path::PathBuf;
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
    /// Builds the sample database: the shared captures + the simulated labelled set.
    BuildSample {
        /// The shared captures (default: RECOIL_MOCAP_DIR, ../shared/mocap or ./data).
        #[arg(long)]
        mocap_dir: Option<PathBuf>,
        #[arg(long, env = "RECOIL_DB", default_value = DEFAULT_DB)]
        db: PathBuf,
        /// Manifest written by `recoil simulate-pushes --preset sample`, if already run.
        #[arg(long)]
        sim_manifest: Option<PathBuf>,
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
        DbCommand::BuildSample {
            mocap_dir,
            db,
            sim_manifest,
            batch,
        } => {
            let mocap_dir = mocap_dir
                .or_else(crate::mocap::data_dir)
                .context("no mocap folder: pass --mocap-dir or set RECOIL_MOCAP_DIR")?;
            let opts = SampleOptions {
                mocap_dir,
                db_path: db.clone(),
                sim_manifest,
                work_dir: None,
                batch_size: batch.max(1),
            };
            let bar = Arc::new(Bar::new(0));
            let s = rt.block_on(store::sample::build(&opts, bar.clone()))?;
            bar.0.finish_and_clear();
            print_report(&s.real, &db, false)?;
            match &s.simulated {
                Some(r) => print_report(r, &db, false)?,
                None => eprintln!(
                    "note: no simulated set (simulate-pushes not available yet; pass --sim-manifest)"
                ),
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
