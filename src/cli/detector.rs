//! `recoil detector-eval --pushes DIR --input DIR [--part tune|held-out|all] [--min-accel A,B,…]`:
//! the perturbation detector's figures on one part of the hold-out split
//! ([`evaluate::held_out_clips`]): hit rates per strength on the simulated windows of
//! `--pushes` (a `simulate-pushes` output) whose base clip is in the part, and false alarms per
//! minute on the part's clean CMU and LAFAN1 walks and runs. One line per `--min-accel` value
//! (a threshold sweep); the other settings are the defaults unless given.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use rayon::prelude::*;

use crate::analysis::perturbation::{self, DetectorConfig, Statistic};
use crate::labels::{MotionType, Strength};
use crate::mocap::manifest::{ClipEntry, Manifest};
use crate::mocap::{Clip, bvh};
use crate::physics::body::BodyModel;
use crate::physics::sim::evaluate::{self, Outcome};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// A `simulate-pushes --out` folder (its manifest labels the windows).
    #[arg(long)]
    pub pushes: PathBuf,
    /// The mocap folder the base manifest's paths are relative to.
    #[arg(long)]
    pub input: PathBuf,
    /// The base clips' manifest (the one the pushes were simulated from).
    #[arg(long, default_value = "config/mocap-sample.toml")]
    pub manifest: PathBuf,
    #[arg(long, value_enum, default_value_t = Part::All)]
    pub part: Part,
    /// Start from the sensitive setting (`DetectorConfig::sensitive`) instead of the default.
    #[arg(long)]
    pub sensitive: bool,
    /// Thresholds on the statistic (m/s²) to report, comma-separated (default: the default's).
    #[arg(long, value_delimiter = ',')]
    pub min_accel: Vec<f32>,
    #[arg(long)]
    pub min_score: Option<f32>,
    #[arg(long)]
    pub smoothing: Option<f32>,
    #[arg(long)]
    pub cycle_shift: Option<f32>,
    #[arg(long)]
    pub jump_window: Option<f32>,
    #[arg(long)]
    pub cycle_copies: Option<usize>,
    #[arg(long)]
    pub earliest_share: Option<f32>,
    #[arg(long)]
    pub push_window: Option<f32>,
    #[arg(long, value_enum)]
    pub statistic: Option<StatArg>,
    /// Also list every false alarm and every missed B/C push.
    #[arg(long)]
    pub list: bool,
    /// Print the per-frame series (|a_xz| and the statistic) of the windows whose path
    /// contains this text, with the detection, instead of the figures.
    #[arg(long)]
    pub dump: Option<String>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Part {
    Tune,
    HeldOut,
    All,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum StatArg {
    ComAcceleration,
    Unexplained,
    Cyclic,
    Jump,
    JumpAndCycle,
    Impulse,
}

/// A loaded clip with its body.
struct Loaded {
    entry: ClipEntry,
    clip: Clip,
    body: BodyModel,
}

fn load(m: &Manifest, e: &ClipEntry) -> anyhow::Result<Loaded> {
    let mut clip = bvh::read_file(m.resolve(e))?;
    clip.apply(&m.load_options(e));
    let (mass, height) = m.subject(e);
    let body = BodyModel::new(&clip.skeleton, mass, height);
    Ok(Loaded {
        entry: e.clone(),
        clip,
        body,
    })
}

fn in_part(part: Part, held: &HashSet<PathBuf>, p: &Path) -> bool {
    match part {
        Part::All => true,
        Part::Tune => !held.contains(p),
        Part::HeldOut => held.contains(p),
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut base = Manifest::load(&args.manifest)?;
    base.root = Some(args.input.clone());
    let held = evaluate::held_out_clips(&base);
    let bases: Vec<Loaded> = base
        .clips
        .par_iter()
        .filter(|e| e.motion.is_some() && !e.held_out && in_part(args.part, &held, &e.path))
        .filter(|e| base.resolve(e).is_file())
        .map(|e| load(&base, e))
        .collect::<anyhow::Result<_>>()?;
    let pm = Manifest::load(&args.pushes.join("manifest.toml"))?;
    let windows: Vec<Loaded> = pm
        .clips
        .par_iter()
        .filter(|e| {
            e.source
                .as_ref()
                .is_some_and(|s| bases.iter().any(|b| &b.entry.path == s))
        })
        .map(|e| load(&pm, e))
        .collect::<anyhow::Result<_>>()?;
    eprintln!(
        "part {:?}: {} base clips ({} clean walks/runs), {} simulated windows",
        args.part,
        bases.len(),
        bases
            .iter()
            .filter(|b| evaluate::is_clean_gait(&b.entry))
            .count(),
        windows.len()
    );
    let mut cfg = if args.sensitive {
        DetectorConfig::sensitive()
    } else {
        DetectorConfig::default()
    };
    if let Some(s) = args.statistic {
        cfg.statistic = match s {
            StatArg::ComAcceleration => Statistic::ComAcceleration,
            StatArg::Unexplained => Statistic::Unexplained,
            StatArg::Cyclic => Statistic::Cyclic,
            StatArg::Jump => Statistic::Jump,
            StatArg::JumpAndCycle => Statistic::JumpAndCycle,
            StatArg::Impulse => Statistic::Impulse,
        };
    }
    cfg.min_score = args.min_score.unwrap_or(cfg.min_score);
    cfg.smoothing = args.smoothing.unwrap_or(cfg.smoothing);
    cfg.cycle_shift = args.cycle_shift.unwrap_or(cfg.cycle_shift);
    cfg.jump_window = args.jump_window.unwrap_or(cfg.jump_window);
    cfg.cycle_copies = args.cycle_copies.unwrap_or(cfg.cycle_copies);
    cfg.earliest_share = args.earliest_share.unwrap_or(cfg.earliest_share);
    cfg.push_window = args.push_window.unwrap_or(cfg.push_window);
    let thresholds = if args.min_accel.is_empty() {
        vec![cfg.min_accel]
    } else {
        args.min_accel.clone()
    };
    println!("{cfg:?}");
    if let Some(pat) = &args.dump {
        cfg.min_accel = thresholds[0];
        dump(&cfg, &bases, &windows, pat);
        return Ok(ExitCode::SUCCESS);
    }
    for t in thresholds {
        let c = DetectorConfig {
            min_accel: t,
            ..cfg
        };
        println!("{}", report(&c, &bases, &windows, args.list));
    }
    Ok(ExitCode::SUCCESS)
}

/// One configuration's line: hits per strength and motion, false alarms per minute.
fn report(cfg: &DetectorConfig, bases: &[Loaded], windows: &[Loaded], list: bool) -> String {
    let noise: Vec<_> = bases
        .par_iter()
        .map(|b| perturbation::noise_level(&b.clip, &b.body, cfg))
        .collect();
    let outcomes: Vec<(MotionType, Outcome, String)> = windows
        .par_iter()
        .map(|w| {
            let src = w.entry.source.as_ref().expect("filtered on source");
            let i = bases
                .iter()
                .position(|b| &b.entry.path == src)
                .expect("base");
            let p = &w.entry.perturbations[0];
            let push_frames = (p.duration / w.clip.frame_time).round() as usize;
            let o = evaluate::detect_with(
                &w.clip,
                &w.body,
                (cfg, noise[i]),
                p.frame,
                (p.direction, p.strength),
                push_frames,
            );
            let motion = w.entry.motion.unwrap_or(MotionType::Walk);
            (motion, o, w.entry.path.to_string_lossy().into_owned())
        })
        .collect();
    let alarms: Vec<(String, f32, Vec<perturbation::Detection>)> = bases
        .par_iter()
        .filter(|b| evaluate::is_clean_gait(&b.entry))
        .map(|b| {
            let d = perturbation::detect_with(&b.clip, &b.body, cfg);
            (
                b.entry.path.to_string_lossy().into_owned(),
                b.clip.duration(),
                d,
            )
        })
        .collect();
    let n: usize = alarms.iter().map(|a| a.2.len()).sum();
    let minutes: f32 = alarms.iter().map(|a| a.1).sum::<f32>() / 60.0;
    let rate = |sel: &dyn Fn(&(MotionType, Outcome, String)) -> bool| {
        let s: Vec<&(MotionType, Outcome, String)> = outcomes.iter().filter(|o| sel(o)).collect();
        let k = s.len().max(1) as f32;
        let hit = s.iter().filter(|o| o.1.hit()).count() as f32;
        let dur = s.iter().filter(|o| o.1.hit_during()).count() as f32;
        format!(
            "{:3.0}/{:3.0}% (n {})",
            100.0 * hit / k,
            100.0 * dur / k,
            s.len()
        )
    };
    let mut out = format!(
        "min_accel {:.2}: ±2 / within  A {}  B {}  C {}  | false alarms {n} in {minutes:.1} min = {:.2}/min\n",
        cfg.min_accel,
        rate(&|o| o.1.label_strength == Strength::A),
        rate(&|o| o.1.label_strength == Strength::B),
        rate(&|o| o.1.label_strength == Strength::C),
        n as f32 / minutes.max(1e-6)
    );
    for m in MotionType::ALL {
        out += &format!(
            "    {m:5}  A {}  B {}  C {}\n",
            rate(&|o| o.0 == *m && o.1.label_strength == Strength::A),
            rate(&|o| o.0 == *m && o.1.label_strength == Strength::B),
            rate(&|o| o.0 == *m && o.1.label_strength == Strength::C),
        );
    }
    if list {
        for (p, _, d) in &alarms {
            for x in d {
                out += &format!(
                    "    false alarm {p} t {:.2} s score {:.1} stat {:.2}\n",
                    x.time, x.score, x.statistic
                );
            }
        }
        for (_, o, p) in outcomes
            .iter()
            .filter(|o| o.1.label_strength != Strength::A)
        {
            if !o.hit() {
                out += &format!(
                    "    miss {p} label {} got {:?}\n",
                    o.label_frame, o.detected
                );
            }
        }
    }
    out
}

/// The per-frame series of matching windows (every frame at 30 fps, every 4th above).
fn dump(cfg: &DetectorConfig, bases: &[Loaded], windows: &[Loaded], pat: &str) {
    for w in windows
        .iter()
        .filter(|w| w.entry.path.to_string_lossy().contains(pat))
    {
        let src = w.entry.source.as_ref().expect("filtered on source");
        let b = bases.iter().find(|b| &b.entry.path == src).expect("base");
        let noise = perturbation::noise_level(&b.clip, &b.body, cfg);
        let (acc, stat, period) =
            perturbation::trace(&w.clip, &w.body, cfg, noise.and_then(|n| n.period));
        let det = perturbation::detect_window(&w.clip, &w.body, cfg, noise);
        println!(
            "{}: label frame {}, {noise:?}, period {period:?}\n  {det:?}",
            w.entry.path.display(),
            w.entry.perturbations[0].frame
        );
        let step = if w.clip.frame_time < 0.02 { 4 } else { 1 };
        for f in (0..w.clip.frames()).step_by(step) {
            println!("  {f:4} |a| {:6.2} stat {:6.2}", acc[f], stat[f]);
        }
    }
}
