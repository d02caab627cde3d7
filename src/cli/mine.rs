//! `recoil mine-pushes --input DIR [--manifest FILE] [--match push,stumble,fall] [--min-score Z]
//! [--out FILE]`: real being-pushed reactions from captures whose takes were recorded with
//! pushes (LAFAN1's `push*`, `pushAndStumble*`, `pushAndFall*`). The perturbation detector
//! finds each push and estimates its force; the confident ones (robust z-score of the peak at
//! least `--min-score`) are kept and written as a manifest of labelled events that
//! `recoil ingest --manifest` takes as it is. Prints every detection with its confidence.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use rayon::prelude::*;

use crate::analysis::{self, perturbation};
use crate::mocap::bvh;
use crate::mocap::manifest::{ClipEntry, Manifest, PerturbationLabel};
use crate::physics::body::BodyModel;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The mocap folder the manifest's paths are relative to (e.g. ../shared/mocap).
    #[arg(long)]
    pub input: PathBuf,
    /// The manifest listing the captures (their units and subjects).
    #[arg(long, default_value = "config/mocap-sample.toml")]
    pub manifest: PathBuf,
    /// Takes whose file name contains one of these words (case-insensitive) are mined.
    #[arg(long, value_delimiter = ',', default_value = "push,stumble,fall")]
    pub r#match: Vec<String>,
    /// Least confidence (the peak's robust z-score against the take's own noise) of a push kept.
    #[arg(long, default_value_t = 8.0)]
    pub min_score: f32,
    /// The detector's sensitive setting (more pushes found, more false ones).
    #[arg(long)]
    pub sensitive: bool,
    /// Where the manifest of kept pushes goes (printed only without it).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// One mined take.
struct Mined {
    entry: ClipEntry,
    found: Vec<perturbation::Detection>,
    minutes: f32,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut base = Manifest::load(&args.manifest)?;
    base.root = Some(args.input.clone());
    let words: Vec<String> = args.r#match.iter().map(|w| w.to_lowercase()).collect();
    let picked: Vec<&ClipEntry> = base
        .clips
        .iter()
        .filter(|e| {
            let name = e
                .path
                .file_name()
                .map(|n| n.to_string_lossy().to_lowercase())
                .unwrap_or_default();
            words.iter().any(|w| name.contains(w.as_str())) && base.resolve(e).is_file()
        })
        .collect();
    anyhow::ensure!(
        !picked.is_empty(),
        "no take of {} under {} has {} in its name",
        args.manifest.display(),
        args.input.display(),
        words.join(" or ")
    );
    let cfg = if args.sensitive {
        perturbation::DetectorConfig::sensitive()
    } else {
        perturbation::DetectorConfig::default()
    };
    eprintln!("mining {} takes…", picked.len());
    let mined: Vec<Mined> = picked
        .par_iter()
        .map(|e| -> anyhow::Result<Mined> {
            let path = base.resolve(e);
            let mut clip =
                bvh::read_file(&path).with_context(|| format!("reading {}", path.display()))?;
            clip.apply(&base.load_options(e));
            let (mass, height) = base.subject(e);
            let body = BodyModel::new(&clip.skeleton, mass, height);
            let found = perturbation::detect_with(&clip, &body, &cfg);
            let mut entry = (*e).clone();
            entry.motion = entry.motion.or(Some(analysis::classify(&clip)));
            Ok(Mined {
                entry,
                found,
                minutes: clip.duration() / 60.0,
            })
        })
        .collect::<anyhow::Result<_>>()?;
    let mut out = Manifest {
        root: Some(args.input.clone()),
        ..Manifest::default()
    };
    let (mut total, mut kept, mut minutes) = (0, 0, 0.0);
    println!(
        "| take | minutes | pushes found | kept (score ≥ {}) |",
        args.min_score
    );
    println!("|---|---|---|---|");
    for m in mined {
        let keep: Vec<&perturbation::Detection> = m
            .found
            .iter()
            .filter(|d| d.score >= args.min_score)
            .collect();
        println!(
            "| {} | {:.1} | {} | {} |",
            m.entry.path.display(),
            m.minutes,
            m.found.len(),
            keep.len()
        );
        for d in &m.found {
            println!(
                "|   {:.2} s (frame {}) | score {:.1} | {} {} {}, {:.1} N·s | {} |",
                d.time,
                d.frame,
                d.score,
                d.strength,
                d.direction,
                d.exertion,
                d.impulse,
                if d.score >= args.min_score {
                    "kept"
                } else {
                    "dropped"
                }
            );
        }
        total += m.found.len();
        kept += keep.len();
        minutes += m.minutes;
        if keep.is_empty() {
            continue;
        }
        let mut entry = m.entry.clone();
        entry.perturbations = keep
            .iter()
            .map(|d| PerturbationLabel {
                frame: d.frame,
                exertion: d.exertion,
                strength: d.strength,
                direction: d.direction,
                force: d.force.to_array(),
                duration: d.duration,
                impulse: d.impulse,
                seed: None,
            })
            .collect();
        out.clips.push(entry);
    }
    println!(
        "\n{kept} of {total} detected pushes kept (score ≥ {}) in {:.1} minutes of pushed takes.",
        args.min_score, minutes
    );
    if let Some(path) = &args.out {
        std::fs::write(path, out.to_toml())
            .with_context(|| format!("writing {}", path.display()))?;
        eprintln!("wrote {} ({} takes)", path.display(), out.clips.len());
    }
    Ok(ExitCode::SUCCESS)
}
