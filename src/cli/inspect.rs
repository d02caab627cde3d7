//! `recoil inspect FILE...`: skeleton, rate, duration, units, motion type and detected
//! perturbations of BVH files, as text or JSON. A file that cannot be read is reported with its
//! path and line; the others are still inspected, and the exit code is non-zero.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use serde::Serialize;

use crate::analysis::{self, Detection, MotionFeatures};
use crate::labels::MotionType;
use crate::mocap::clip::{ScaleEstimate, estimate_scale};
use crate::mocap::manifest::Manifest;
use crate::mocap::roles;
use crate::mocap::up::{UpAxis, detect_up, make_y_up};
use crate::mocap::{Clip, LoadOptions, Scale, bvh};
use crate::physics::body::BodyModel;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// BVH files (.bvh or .bvh.gz).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Print JSON (one array of reports) instead of text.
    #[arg(long)]
    pub json: bool,
    /// Frame rate (Hz) to use instead of the file's Frame Time.
    #[arg(long)]
    pub fps: Option<f32>,
    /// Leading frames to drop (1 for an added T-pose).
    #[arg(long)]
    pub skip_frames: Option<usize>,
    /// Metres per file unit (0.01 for centimetres); default: estimated.
    #[arg(long)]
    pub scale: Option<f32>,
    /// Take fps, skip_frames, scale and the subject from this manifest's entry for each file
    /// (matched by path, else by file name); flags given on the command line win.
    #[arg(long)]
    pub manifest: Option<PathBuf>,
}

/// Everything `inspect` says about one file.
#[derive(Debug, Serialize)]
pub struct Report {
    pub path: PathBuf,
    pub joints: usize,
    pub depth: u32,
    pub channels: usize,
    pub topology_id: String,
    /// The file's up axis (as read or detected) and the detection's confidence.
    pub up_axis: String,
    pub up_confidence: f32,
    /// Every joint's solved role (from the structure; the name as a hint) and confidence.
    pub roles: Vec<JointRole>,
    /// Joints that drive no body segment (placeholder roots, twist bones, props, helpers).
    pub extras: Vec<String>,
    /// Mean confidence of the mapping (1 = every name agrees with the structure).
    pub role_confidence: f32,
    /// Share of the core roles found (pelvis, spine, head, both legs and arms).
    pub role_coverage: f32,
    pub role_warnings: Vec<String>,
    pub frames: usize,
    pub fps: f32,
    pub duration_s: f32,
    pub skipped_frames: usize,
    pub starts_with_rest_pose: bool,
    /// Metres per file unit used.
    pub scale: f32,
    /// What the estimate from the poses says (for comparison with `scale`).
    pub scale_estimate: ScaleEstimate,
    /// Motion type from the manifest, when it gives one.
    pub labelled_motion: Option<MotionType>,
    pub motion: MotionType,
    pub motion_features: MotionFeatures,
    pub body_mass_kg: f32,
    pub perturbations: Vec<Detection>,
}

/// One joint's solved role.
#[derive(Debug, Serialize)]
pub struct JointRole {
    pub name: String,
    pub role: String,
    pub side: String,
    /// 1 = the name agrees, 0.75 = the name says nothing, 0.5 = the name says otherwise.
    pub confidence: f32,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let manifest = match &args.manifest {
        Some(p) => Some(Manifest::load(p).with_context(|| format!("reading {}", p.display()))?),
        None => None,
    };
    let mut reports = Vec::new();
    let mut failed = false;
    for path in &args.files {
        match inspect(path, &args, manifest.as_ref()) {
            Ok(r) => {
                if !args.json {
                    print_text(&mut std::io::stdout().lock(), &r);
                }
                reports.push(r);
            }
            Err(e) => {
                eprintln!("error: {e:#}");
                failed = true;
            }
        }
    }
    if args.json {
        // A closed pipe (`| head`) is not an error worth a panic.
        let _ = writeln!(
            std::io::stdout().lock(),
            "{}",
            serde_json::to_string_pretty(&reports)?
        );
    }
    Ok(if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}

/// Reads and analyses one file. Errors carry the path (and the line, for format errors).
pub fn inspect(path: &Path, args: &Args, manifest: Option<&Manifest>) -> anyhow::Result<Report> {
    // The load error names the path and line already; flatten it so the chain does not repeat.
    let mut clip = bvh::read_file(path).map_err(|e| anyhow::anyhow!("{e}"))?;
    let entry = manifest.and_then(|m| m.entry_for(path));
    let mut opts = match (manifest, entry) {
        (Some(m), Some(e)) => m.load_options(e),
        _ => LoadOptions::default(),
    };
    if let Some(f) = args.fps {
        anyhow::ensure!(f.is_finite() && f > 0.0, "--fps {f} must be positive");
        opts.fps = Some(f);
    }
    if let Some(s) = args.skip_frames {
        opts.skip_frames = s;
    }
    if let Some(s) = args.scale {
        anyhow::ensure!(s.is_finite() && s > 0.0, "--scale {s} must be positive");
        opts.scale = Scale::Fixed(s);
    }
    let (mass, height) = match (manifest, entry) {
        (Some(m), Some(e)) => m.subject(e),
        _ => (
            crate::physics::body::DEFAULT_MASS,
            crate::physics::body::DEFAULT_HEIGHT,
        ),
    };
    let rest = clip.starts_with_rest_pose();
    let skipped = if opts.skip_frames < clip.frames() {
        opts.skip_frames
    } else {
        0
    };
    // The estimate in file units, before any scale is applied (on a Y-up copy).
    let detected = detect_up(&clip);
    if opts.up == UpAxis::Auto {
        opts.up = detected.up;
    }
    let mut upright = clip.clone();
    make_y_up(&mut upright, opts.up);
    let scale_estimate = estimate_scale(&upright);
    let up = (opts.up, detected.confidence);
    let scale = clip.apply(&opts);
    let body = BodyModel::new(&clip.skeleton, mass, height);
    Ok(report(
        path,
        &clip,
        up,
        skipped,
        rest,
        scale,
        scale_estimate,
        entry.and_then(|e| e.motion),
        &body,
    ))
}

#[allow(clippy::too_many_arguments)]
fn report(
    path: &Path,
    clip: &Clip,
    up: (UpAxis, f32),
    skipped_frames: usize,
    starts_with_rest_pose: bool,
    scale: f32,
    scale_estimate: ScaleEstimate,
    labelled_motion: Option<MotionType>,
    body: &BodyModel,
) -> Report {
    let skel = &clip.skeleton;
    let map = roles::solve(skel);
    let joint_roles: Vec<JointRole> = skel
        .names
        .iter()
        .zip(map.roles.iter().zip(&map.confidence))
        .map(|(name, ((role, side), c))| JointRole {
            name: name.clone(),
            role: format!("{role:?}"),
            side: format!("{side:?}"),
            confidence: *c,
        })
        .collect();
    let extras = joint_roles
        .iter()
        .filter(|r| r.role == "Extra")
        .map(|r| r.name.clone())
        .collect();
    Report {
        path: path.to_path_buf(),
        joints: skel.len(),
        depth: skel.depths().into_iter().max().unwrap_or(0),
        channels: skel.channel_count(),
        topology_id: skel.topology_id(),
        up_axis: up.0.as_str().into(),
        up_confidence: up.1,
        roles: joint_roles,
        extras,
        role_confidence: map.overall_confidence(),
        role_coverage: map.core_coverage(),
        role_warnings: map.warnings.clone(),
        frames: clip.frames(),
        fps: clip.fps(),
        duration_s: clip.duration(),
        skipped_frames,
        starts_with_rest_pose,
        scale,
        scale_estimate,
        labelled_motion,
        motion: analysis::classify(clip),
        motion_features: analysis::features(clip),
        body_mass_kg: body.total_mass,
        perturbations: analysis::detect(clip, body),
    }
}

fn print_text(o: &mut impl Write, r: &Report) {
    let _ = writeln!(o, "{}", r.path.display());
    let _ = writeln!(
        o,
        "  skeleton: {} joints, depth {}, {} channels, topology {}",
        r.joints, r.depth, r.channels, r.topology_id
    );
    let _ = writeln!(
        o,
        "  up axis: {} (detection confidence {:.2})",
        r.up_axis, r.up_confidence
    );
    let _ = writeln!(
        o,
        "  roles: core coverage {:.0} %, confidence {:.2}, {} extra{}",
        r.role_coverage * 100.0,
        r.role_confidence,
        r.extras.len(),
        if r.extras.is_empty() {
            String::new()
        } else {
            format!(" ({})", r.extras.join(", "))
        }
    );
    for j in &r.roles {
        let flag = if j.confidence < 0.6 {
            "  (name says otherwise)"
        } else {
            ""
        };
        let _ = writeln!(o, "    {:<24} {}/{}{}", j.name, j.role, j.side, flag);
    }
    for w in &r.role_warnings {
        let _ = writeln!(o, "  warning: {w}");
    }
    let _ = writeln!(
        o,
        "  motion: {} frames at {:.2} fps = {:.2} s (skipped {}; frame 0 rest pose: {})",
        r.frames, r.fps, r.duration_s, r.skipped_frames, r.starts_with_rest_pose
    );
    let _ = writeln!(
        o,
        "  units: {:.5} m per unit (estimate: {} = {:.5}, body ~{:.2} m)",
        r.scale, r.scale_estimate.unit, r.scale_estimate.factor, r.scale_estimate.height_m
    );
    let f = &r.motion_features;
    let _ = writeln!(
        o,
        "  motion type: {}{} (arm swing {:.0} deg, root rise {:.3}, bob {:.3} leg lengths)",
        r.motion,
        r.labelled_motion
            .map_or(String::new(), |m| format!(" (manifest: {m})")),
        f.arm_swing_deg,
        f.root_rise,
        f.root_bob
    );
    let _ = writeln!(
        o,
        "  perturbations: {} ({:.2}/min)",
        r.perturbations.len(),
        r.perturbations.len() as f32 / r.duration_s.max(1e-3) * 60.0
    );
    for d in &r.perturbations {
        let _ = writeln!(
            o,
            "    frame {} (t {:.2} s): score {:.1}, {:.2} m/s², from {}, {:.1} N·s ({}) over ~{:.2} s, at {}",
            d.frame,
            d.time,
            d.score,
            d.accel,
            d.direction,
            d.impulse,
            d.strength,
            d.duration,
            d.exertion
        );
    }
}
