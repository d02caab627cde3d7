//! `recoil simulate-pushes --input DIR --out DIR [--preset sample|full] [--seed N]
//! [--side-by-side] [--plot]`: the labelled perturbation database, simulated on real captures.
//!
//! Base clips are the manifest's clips with a motion type (default `config/mocap-sample.toml`,
//! paths relative to `--input`). Every result is a BVH window (centimetres) under `--out`, and
//! one manifest, `--out/manifest.toml`, labels them all. The detector's reading of the windows
//! (against the noise level of the whole base clip) is written to `--out/detector.md`.

mod plot;
mod plot_path;
mod summary;

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context as _;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

use crate::analysis::perturbation::{self, DetectorConfig, NoiseLevel};
use crate::labels::MotionType;
use crate::mocap::manifest::{ClipEntry, Manifest, PerturbationLabel};
use crate::mocap::{Clip, bvh};
use crate::physics::body::BodyModel;
use crate::physics::sim::evaluate::{self, Outcome};
use crate::physics::sim::plan::{self, BaseClip, Job, Preset};
use crate::physics::sim::{SimConfig, SimResult, simulate_push};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The mocap folder the manifest's paths are relative to (e.g. ../shared/mocap).
    #[arg(long)]
    pub input: PathBuf,
    /// Where the windows, the manifest and the detector report go (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Manifest naming the base clips and their motion types.
    #[arg(long, default_value = "config/mocap-sample.toml")]
    pub manifest: PathBuf,
    #[arg(long, value_enum, default_value_t = PresetArg::Sample)]
    pub preset: PresetArg,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Also write the capture window beside each result (`*_capture.bvh`, 1 m to the side).
    #[arg(long)]
    pub side_by_side: bool,
    /// Also write PNGs (COM deviation, COM path and footsteps seen from above, per-joint
    /// momentum) for the first strength-C push of every motion type × exertion, and for the
    /// first walk of every outcome (`plots/walk_<outcome>.png`).
    #[arg(long)]
    pub plot: bool,
    /// Physical reactions: from the push on nothing external holds the body; its path, its
    /// recovery steps (placed from the capture point, quick steps when needed) and any fall
    /// come from an inverted pendulum over the feet, the body parts from the tracking
    /// simulation; every window is labelled with its outcome (sway, step, stumble, fall).
    /// Without it the root spring holds the body throughout (`db build-sample` simulates physically).
    #[arg(long)]
    pub physical: bool,
    /// At most this many pushes (0 = the whole preset), taken evenly from the plan.
    #[arg(long, default_value_t = 0)]
    pub limit: usize,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum PresetArg {
    Sample,
    Full,
}

/// A loaded base clip.
struct Base {
    rel: PathBuf,
    motion: MotionType,
    clip: Clip,
    body: BodyModel,
    /// The detector's noise level on the whole base clip (default, sensitive settings).
    noise: [Option<NoiseLevel>; 2],
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    let bases = load_bases(&args.manifest, &args.input)?;
    let cfg = if args.physical {
        SimConfig::physical()
    } else {
        SimConfig::default()
    };
    let descr: Vec<BaseClip> = bases
        .iter()
        .map(|b| BaseClip {
            motion: b.motion,
            frames: b.clip.frames(),
            frame_time: b.clip.frame_time,
        })
        .collect();
    let preset = match args.preset {
        PresetArg::Sample => Preset::Sample,
        PresetArg::Full => Preset::Full,
    };
    let mut jobs = plan::plan(&descr, preset, args.seed, &cfg);
    eprintln!(
        "planned {} pushes on {} base clips",
        jobs.len(),
        bases.len()
    );
    if args.limit > 0 && jobs.len() > args.limit {
        let step = jobs.len() as f32 / args.limit as f32;
        jobs = (0..args.limit)
            .map(|i| jobs[(i as f32 * step) as usize].clone())
            .collect();
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let bar = ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} pushes ({eta})")
            .expect("static template"),
    );
    let plotted = plot_choice(&jobs, &bases, args.plot);
    let results: Vec<anyhow::Result<JobResult>> = jobs
        .par_iter()
        .enumerate()
        .map(|(i, job)| {
            let r = run_job(&bases[job.clip], job, &cfg, &args, plotted[i]);
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    let mut manifest = Manifest::default();
    let (mut outcomes, mut sensitive_outcomes) = (Vec::new(), Vec::new());
    let (mut sim_seconds, mut max_sink) = (0.0, 0.0f32);
    let mut reactions = Vec::new();
    for r in results {
        let r = r?;
        max_sink = max_sink.max(r.max_sink);
        manifest.clips.push(r.entry);
        outcomes.push(r.detector[0]);
        sensitive_outcomes.push(r.detector[1]);
        sim_seconds += r.seconds;
        reactions.push(r.reaction);
    }
    let path = args.out.join("manifest.toml");
    std::fs::write(&path, manifest.to_toml())
        .with_context(|| format!("writing {}", path.display()))?;
    let motions: Vec<MotionType> = jobs.iter().map(|j| bases[j.clip].motion).collect();
    let report = format!(
        "## Default detector\n\n{}{}\n## Sensitive detector ({:?}, min_accel {}, min_score {})\n\n{}{}",
        evaluate::summarise(&outcomes).to_markdown(),
        breakdown(&outcomes, &motions),
        sensitive().statistic,
        sensitive().min_accel,
        sensitive().min_score,
        evaluate::summarise(&sensitive_outcomes).to_markdown(),
        breakdown(&sensitive_outcomes, &motions),
    );
    std::fs::write(args.out.join("detector.md"), &report)?;
    let reaction_report = summary::to_markdown(&reactions);
    std::fs::write(args.out.join("outcomes.md"), &reaction_report)?;
    if args.plot {
        plot_outcomes(&jobs, &bases, &reactions, &cfg, &args.out)?;
    }
    let wall = started.elapsed().as_secs_f32();
    println!(
        "{} pushes on {} base clips, {:.0} s simulated in {:.1} s wall ({:.1}× real time, {} threads)",
        jobs.len(),
        bases.len(),
        sim_seconds,
        wall,
        sim_seconds / wall.max(1e-3),
        rayon::current_num_threads()
    );
    println!(
        "deepest any body part went into the ground: {:.2} cm\nmanifest: {}\n\n\
         reactions (outcomes.md):\n{reaction_report}\n\
         detector on the simulated windows:\n{report}",
        max_sink * 100.0,
        path.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The sensitive detector ([`DetectorConfig::sensitive`]), reported beside the default (whose
/// 3.6 m/s² floor is above what pushes of band A and most of B cause on a 70 kg body).
fn sensitive() -> DetectorConfig {
    DetectorConfig::sensitive()
}

/// Hit rates per motion type and per strength level.
fn breakdown(outcomes: &[Outcome], motions: &[MotionType]) -> String {
    let mut out = String::from("\n");
    for m in MotionType::ALL {
        let sel: Vec<Outcome> = outcomes
            .iter()
            .zip(motions)
            .filter(|(_, k)| *k == m)
            .map(|(o, _)| *o)
            .collect();
        out += &format!("- {m}: {}\n", evaluate::summarise(&sel).rates_line());
    }
    for s in crate::labels::Strength::ALL {
        let sel: Vec<Outcome> = outcomes
            .iter()
            .filter(|o| o.label_strength == *s)
            .copied()
            .collect();
        out += &format!(
            "- strength {s}: {}\n",
            evaluate::summarise(&sel).rates_line()
        );
    }
    out
}

/// The manifest's clips with a motion type, loaded and scaled.
fn load_bases(manifest: &Path, input: &Path) -> anyhow::Result<Vec<Base>> {
    let mut m = Manifest::load(manifest)?;
    m.root = Some(input.to_path_buf());
    let mut out = Vec::new();
    for entry in m.clips.iter() {
        let Some(motion) = entry.motion else { continue };
        let path = m.resolve(entry);
        // Held-out families are evaluation input, and a partial copy may lack a capture.
        if entry.held_out || !path.is_file() {
            continue;
        }
        let mut clip = bvh::read_file(&path)?;
        clip.apply(&m.load_options(entry));
        let (mass, height) = m.subject(entry);
        let body = BodyModel::new(&clip.skeleton, mass, height);
        let noise = [DetectorConfig::default(), sensitive()]
            .map(|c| perturbation::noise_level(&clip, &body, &c));
        out.push(Base {
            rel: entry.path.clone(),
            motion,
            clip,
            body,
            noise,
        });
    }
    anyhow::ensure!(
        !out.is_empty(),
        "{}: no clip with a motion type",
        manifest.display()
    );
    Ok(out)
}

/// Which jobs get a plot: the first strength-C push of every motion type × exertion.
fn plot_choice(jobs: &[Job], bases: &[Base], on: bool) -> Vec<bool> {
    let mut seen = std::collections::HashSet::new();
    jobs.iter()
        .map(|j| {
            on && j.strength == crate::labels::Strength::C
                && seen.insert((bases[j.clip].motion, j.push.exertion))
        })
        .collect()
}

/// The base clip's file name without its extension.
fn clip_name(base: &Base) -> String {
    base.rel
        .file_stem()
        .map_or("clip".into(), |s| s.to_string_lossy().into_owned())
}

/// A plot's title: the clip, the push and its outcome.
fn plot_title(base: &Base, job: &Job, r: &crate::physics::sim::SimResult) -> String {
    let outcome = r
        .outcome
        .map_or("no outcome".to_string(), |o| o.to_string());
    format!(
        "{} at {:.2} s: {} push, {:.0} N·s, at the {} from the {} → {outcome}",
        clip_name(base),
        job.push.frame as f32 * base.clip.frame_time,
        job.strength.to_string().to_uppercase(),
        job.push.impulse,
        job.push.exertion,
        job.direction,
    )
}

/// File stem of a result: base clip, push frame and labels.
fn stem(base: &Base, job: &Job) -> String {
    format!(
        "{}_f{}_{}_{}_{}",
        clip_name(base),
        job.push.frame,
        job.push.exertion,
        job.strength,
        job.direction
    )
}

/// What one simulated push gives the run.
struct JobResult {
    entry: ClipEntry,
    /// The default and the sensitive detector's reading.
    detector: [Outcome; 2],
    /// Seconds simulated and the deepest sink (m).
    seconds: f32,
    max_sink: f32,
    reaction: summary::Reaction,
}

fn run_job(
    base: &Base,
    job: &Job,
    cfg: &SimConfig,
    args: &Args,
    plot_it: bool,
) -> anyhow::Result<JobResult> {
    let r = simulate_push(&base.clip, &base.body, &job.push, cfg)
        .with_context(|| format!("{}: push at frame {}", base.rel.display(), job.push.frame))?;
    let rel = PathBuf::from(base.motion.as_str()).join(format!("{}.bvh", stem(base, job)));
    let file = args.out.join(&rel);
    if let Some(dir) = file.parent() {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(&file, bvh::to_string(&r.clip, 0.01))
        .with_context(|| format!("writing {}", file.display()))?;
    let capture = base
        .clip
        .slice(r.window_start, r.window_start + r.clip.frames());
    if args.side_by_side {
        write_side_by_side(&capture, &r, &file)?;
    }
    if plot_it {
        let title = plot_title(base, job, &r);
        plot::write(
            &file.with_extension("png"),
            &title,
            &capture,
            &r,
            &base.body,
        )?;
    }
    let push_frames = (job.push.duration / r.clip.frame_time).round() as usize;
    let label = (job.direction, job.strength);
    let pf = r.push_frame_in_window;
    let (default, sens) = (DetectorConfig::default(), sensitive());
    let outcomes = [
        evaluate::detect_with(
            &r.clip,
            &base.body,
            (&default, base.noise[0]),
            pf,
            label,
            push_frames,
        ),
        evaluate::detect_with(
            &r.clip,
            &base.body,
            (&sens, base.noise[1]),
            pf,
            label,
            push_frames,
        ),
    ];
    let reaction = summary::Reaction::of(base.motion, job.strength, &r, &capture, &base.body);
    Ok(JobResult {
        entry: entry(base, job, &r, rel),
        detector: outcomes,
        seconds: r.clip.duration(),
        max_sink: r.max_sink,
        reaction,
    })
}

/// For the first walk of every outcome (of the strength that most often ends that way, when
/// there is one): simulates it again (deterministic) and plots it to
/// `out/plots/walk_<outcome>.png`.
fn plot_outcomes(
    jobs: &[Job],
    bases: &[Base],
    reactions: &[summary::Reaction],
    cfg: &SimConfig,
    out: &Path,
) -> anyhow::Result<()> {
    let dir = out.join("plots");
    std::fs::create_dir_all(&dir)?;
    use crate::labels::{Outcome, Strength};
    for o in Outcome::ALL {
        // The strength that usually ends this way first (a sway from a nudge, a fall from a
        // shove), else any walk that ended so.
        let typical = match o {
            Outcome::Sway => Strength::A,
            Outcome::Step => Strength::B,
            Outcome::Stumble | Outcome::Fall => Strength::C,
        };
        let walk = |i: &usize| {
            bases[jobs[*i].clip].motion == MotionType::Walk && reactions[*i].outcome == Some(*o)
        };
        let Some(i) = (0..jobs.len())
            .filter(walk)
            .find(|&i| jobs[i].strength == typical)
            .or_else(|| (0..jobs.len()).find(walk))
        else {
            continue;
        };
        let (job, base) = (&jobs[i], &bases[jobs[i].clip]);
        let r = simulate_push(&base.clip, &base.body, &job.push, cfg)?;
        let capture = base
            .clip
            .slice(r.window_start, r.window_start + r.clip.frames());
        let file = dir.join(format!("walk_{o}.png"));
        plot::write(&file, &plot_title(base, job, &r), &capture, &r, &base.body)?;
        eprintln!(
            "plot {}: {} {} {} {}, peak COM deviation {:.0} cm",
            file.display(),
            stem(base, job),
            job.push.impulse,
            job.push.exertion,
            job.direction,
            reactions[i].peak_deviation * 100.0
        );
    }
    Ok(())
}

/// The capture window, moved 1 m to the body's left (heading frame at the push), so a viewer
/// shows both side by side.
fn write_side_by_side(capture: &Clip, r: &SimResult, file: &Path) -> anyhow::Result<()> {
    let mut c = capture.clone();
    let left = r.force_world.cross(glam::Vec3::Y).normalize_or_zero();
    let side = if left == glam::Vec3::ZERO {
        glam::Vec3::X
    } else {
        left
    };
    c.root_translation.iter_mut().for_each(|p| *p += side);
    let path = file.with_file_name(format!(
        "{}_capture.bvh",
        file.file_stem().unwrap_or_default().to_string_lossy()
    ));
    std::fs::write(&path, bvh::to_string(&c, 0.01))
        .with_context(|| format!("writing {}", path.display()))
}

/// The manifest entry of a result: written in centimetres at the clip's own rate.
fn entry(base: &Base, job: &Job, r: &SimResult, rel: PathBuf) -> ClipEntry {
    let f = r.force_heading;
    ClipEntry {
        path: rel,
        motion: Some(base.motion),
        fps: Some(r.clip.fps()),
        skip_frames: Some(0),
        scale: Some(0.01),
        // The windows are written Y-up whatever the base capture's file was.
        up: Some(crate::mocap::up::UpAxis::Y),
        held_out: false,
        subject_mass: Some(base.body.total_mass),
        subject_height: Some(base.body.height),
        source: Some(base.rel.clone()),
        pushes: None,
        outcome: r.outcome,
        perturbations: vec![PerturbationLabel {
            frame: r.push_frame_in_window,
            exertion: job.push.exertion,
            strength: job.strength,
            direction: job.direction,
            force: [f.x, f.y, f.z],
            duration: job.push.duration,
            impulse: job.push.impulse,
            seed: Some(job.seed),
        }],
    }
}
