//! Where the served index comes from: the SQLite database, built from the MoCap sample when
//! missing ("the embedded default").
//!
//! HOOK: the store (issue 4) is not on main yet. Until it is, [`load`] builds an in-memory
//! index straight from the sample's BVH files with placeholder events ([`demo_index`]), and
//! says so in the log; the database path is not read or written.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::bail;

use super::config::Config;
use crate::engine::index::{ClipRecord, EventRecord, Index};
use crate::labels::{Direction, Exertion, MotionType, Strength, SubsetKey};
use crate::mocap::{LoadOptions, bvh};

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
     shared/mocap/lafan1/SOURCES.md). Download the files named there into that layout."
        .to_string()
}

/// The index to serve, per the configuration, with a progress bar on stderr when `progress`.
pub fn load(config: &Config, progress: bool) -> anyhow::Result<Index> {
    let Some(dir) = mocap_dir(config) else {
        bail!("{}", no_mocap_help());
    };
    tracing::warn!(dir = %dir.display(), "store not available yet: serving an in-memory sample index with placeholder events");
    let files = sample_files(&dir);
    if files.is_empty() {
        bail!(
            "{} holds no cmu/{{walk,run,jump}}/*.bvh; {}",
            dir.display(),
            no_mocap_help()
        );
    }
    let bar = progress.then(|| {
        let b = indicatif::ProgressBar::new(files.len() as u64);
        b.set_message("building the sample database");
        b
    });
    let index = demo_index(&files, |_| {
        if let Some(b) = &bar {
            b.inc(1)
        }
    })?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    Ok(index)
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

/// An index from BVH files with placeholder events: every clip gets events at 1/4, 1/2 and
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
