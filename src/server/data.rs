//! Where the served index comes from: the SQLite database ([`crate::store`]), built from the
//! MoCap sample when missing ("the embedded default", [`crate::store::sample::build`]).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context as _, bail};

use super::config::Config;
use crate::engine::index::{ClipRecord, EventRecord, Index};
use crate::labels::{Direction, Exertion, MotionType, Strength, SubsetKey};
use crate::mocap::{LoadOptions, bvh};
use crate::store::{
    self,
    ingest::{FileOutcome, Progress},
    sample::SampleOptions,
};

/// The MoCap folder to build from: the configured one, else [`crate::mocap::data_dir`].
pub fn mocap_dir(config: &Config) -> Option<PathBuf> {
    let d = config.data.mocap_dir.trim();
    if d.is_empty() {
        crate::mocap::data_dir()
    } else {
        Some(PathBuf::from(d)).filter(|p| p.is_dir())
    }
}

/// What to tell someone who has no MoCap data.
pub fn no_mocap_help() -> String {
    "no MoCap data found. recoil needs BVH captures: set --mocap-dir or RECOIL_MOCAP_DIR to a \
     folder laid out like the project's shared/mocap (cmu/{walk,run,jump}/*.bvh, lafan1/...). \
     The sample comes from public sources: the CMU Graphics Lab Motion Capture Database \
     (mocap.cs.cmu.edu; BVH conversions listed with their commits and md5 sums in \
     shared/mocap/cmu/SOURCES.md) and Ubisoft La Forge's LAFAN1 (CC BY-NC-ND 4.0; see \
     shared/mocap/lafan1/SOURCES.md). `recoil fetch-sample` downloads the CMU part (md5-checked) \
     into ./data, where serve looks next."
        .to_string()
}

/// The index to serve, per the configuration: the database, built first from the MoCap sample
/// when it is missing (with a progress bar on stderr when `progress`).
pub async fn load(config: &Config, progress: bool) -> anyhow::Result<Index> {
    let db = &config.data.database;
    if !db.exists() {
        if !config.data.build_if_missing {
            bail!(
                "database {} does not exist (and data.build_if_missing = false)",
                db.display()
            );
        }
        let Some(dir) = mocap_dir(config) else {
            bail!(
                "database {} does not exist and {}",
                db.display(),
                no_mocap_help()
            );
        };
        eprintln!(
            "recoil: no database at {}; building the sample from {}",
            db.display(),
            dir.display()
        );
        // The labelled set: the sample push simulation, written beside the database.
        let sim_dir = PathBuf::from(format!("{}.sim", db.display()));
        let sim_manifest = {
            let (dir, out) = (dir.clone(), sim_dir.clone());
            tokio::task::spawn_blocking(move || crate::cli::db::simulate_sample(&dir, &out, 1))
                .await
                .context("the push simulation panicked")?
                .context("simulating the sample pushes")?
        };
        let opts = SampleOptions {
            mocap_dir: dir,
            db_path: db.clone(),
            sim_manifest: Some(sim_manifest),
            work_dir: Some(sim_dir),
            batch_size: 16,
        };
        let bar: Arc<dyn Progress> = if progress {
            Arc::new(Bar::default())
        } else {
            Arc::new(store::ingest::NoProgress)
        };
        let built = store::sample::build(&opts, bar)
            .await
            .context("building the sample database")?;
        if built.real.ingested == 0 {
            let _ = std::fs::remove_file(db);
            bail!(
                "no BVH file could be ingested from {}; {}",
                opts.mocap_dir.display(),
                no_mocap_help()
            );
        }
    }
    let pool = store::open(db)
        .await
        .with_context(|| format!("opening {}", db.display()))?;
    let index = store::load::load_index(&pool)
        .await
        .context("loading the index")?;
    pool.close().await;
    if index.events.is_empty() {
        tracing::warn!(
            "the database holds no perturbation events: sessions will get FAILED_PRECONDITION on a push"
        );
    }
    Ok(index)
}

/// An indicatif bar over the store's ingest progress.
#[derive(Default)]
struct Bar(std::sync::OnceLock<indicatif::ProgressBar>);

impl Progress for Bar {
    fn start(&self, files: usize) {
        let b = indicatif::ProgressBar::new(files as u64);
        b.set_message("ingesting");
        let _ = self.0.set(b);
    }
    fn file_done(&self, _path: &Path, _outcome: &FileOutcome) {
        if let Some(b) = self.0.get() {
            b.inc(1);
        }
    }
}

impl Drop for Bar {
    fn drop(&mut self) {
        if let Some(b) = self.0.get() {
            b.finish_and_clear();
        }
    }
}

/// The CMU sample files of `dir` with their motion type from the folder name.
pub fn sample_files(dir: &Path) -> Vec<(PathBuf, MotionType)> {
    let mut out = Vec::new();
    for m in MotionType::ALL {
        let Ok(rd) = std::fs::read_dir(dir.join("cmu").join(m.as_str())) else {
            continue;
        };
        let mut files: Vec<PathBuf> = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "bvh"))
            .collect();
        files.sort();
        out.extend(files.into_iter().map(|p| (p, *m)));
    }
    out
}

/// An index straight from BVH files (no database) with placeholder events: every clip gets events at 1/4, 1/2 and
/// 3/4 of its length, their labels cycling through every exertion, strength and direction so
/// each subset key is present. Momenta are left empty (the stand-in engine does not score).
pub fn demo_index(
    files: &[(PathBuf, MotionType)],
    mut tick: impl FnMut(&Path),
) -> anyhow::Result<Index> {
    let mut clips = Vec::new();
    let mut events = Vec::new();
    let mut n = 0usize;
    for (i, (path, motion)) in files.iter().enumerate() {
        let mut clip = bvh::read_file(path)?;
        let skip = usize::from(clip.starts_with_rest_pose());
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        // CMU 16_01/16_02 state 30 fps but are 120 Hz (shared/mocap/cmu/SOURCES.md).
        let fps = name.starts_with("16_").then_some(120.0);
        clip.apply(&LoadOptions {
            skip_frames: skip,
            fps,
            ..Default::default()
        });
        for q in [1, 2, 3] {
            let frame = clip.frames() * q / 4;
            let key = SubsetKey {
                motion: *motion,
                exertion: Exertion::ALL[n % 4],
                strength: Strength::ALL[(n / 4) % 3],
                direction: Direction::ALL[(n / 12) % 4],
            };
            let force = key.direction.unit_force() * 200.0;
            events.push(EventRecord {
                id: (i * 10 + q) as i64,
                clip: i,
                frame,
                key,
                force_heading: force,
                impulse: key.strength.nominal_impulse(),
                labelled: false,
                group: format!("{name}@{frame}"),
                outcome: None,
                momenta: Vec::new(),
            });
            n += 1;
        }
        clips.push(ClipRecord {
            id: i as i64 + 1,
            name,
            topology: clip.skeleton.topology_id(),
            motion: *motion,
            clip: Arc::new(clip),
            mass: 70.0,
            height: 1.78,
        });
        tick(path);
    }
    Ok(Index::build(clips, events))
}
