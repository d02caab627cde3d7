//! The CPU half of ingest, pure: one file's bytes (+ its manifest entry) to everything the
//! database stores about it. No SQL, no async; runs on rayon threads.

use std::path::{Path, PathBuf};

use glam::Vec3;
use sha2::{Digest, Sha256};

use super::detect::Detector;
use crate::labels::{MotionType, SubsetKey};
use crate::mocap::kinematics::Heading;
use crate::mocap::manifest::{ClipEntry, Manifest, PushSearch};
use crate::mocap::{Clip, LoadOptions, bvh};
use crate::physics::body::{BodyModel, DEFAULT_HEIGHT, DEFAULT_MASS};
use crate::physics::momentum::{self, SAMPLE_INTERVAL, SAMPLES_PER_MATCH, Samples};

/// A clip ready to be written.
#[derive(Clone, Debug)]
pub struct Prepared {
    pub path: PathBuf,
    pub name: String,
    /// sha256 (hex) of the file's bytes.
    pub hash: String,
    /// Load options applied: metres, seconds, leading frames dropped.
    pub clip: Clip,
    pub topology: String,
    pub skeleton_json: String,
    pub reference_bvh: String,
    pub scale: f32,
    pub skip_frames: usize,
    pub mass: f32,
    pub height: f32,
    pub motion: MotionType,
    pub motion_labelled: bool,
    /// Base clip of a simulated clip (manifest `source`).
    pub source: Option<String>,
    /// Heading-frame joint momenta every 1/6 s over the whole clip, and the heading yaw (rad)
    /// at each sample.
    pub momenta: Samples,
    pub headings: Vec<f32>,
    pub events: Vec<PreparedEvent>,
}

/// A perturbation event ready to be written.
#[derive(Clone, Debug)]
pub struct PreparedEvent {
    pub frame: usize,
    pub key: SubsetKey,
    /// N, heading frame.
    pub force: Vec3,
    pub duration: f32,
    pub impulse: f32,
    pub labelled: bool,
    pub score: Option<f32>,
    /// Base clip + push time, for leave-one-out.
    pub group: String,
    /// What the push did to the body, when the manifest says (simulated physical reactions).
    pub outcome: Option<crate::labels::Outcome>,
    /// Up to [`SAMPLES_PER_MATCH`] samples every 1/6 s from the push frame.
    pub momenta: Samples,
}

/// sha256 (hex) of a file's bytes: the clip's identity for idempotent ingest.
pub fn content_hash(bytes: &[u8]) -> String {
    hex::encode(Sha256::digest(bytes))
}

/// A clip's name: its file name without `.bvh` / `.bvh.gz`.
pub fn clip_name(path: &Path) -> String {
    let n = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let lower = n.to_ascii_lowercase();
    for ext in [".bvh.gz", ".bvh"] {
        if lower.ends_with(ext) {
            return n[..n.len() - ext.len()].to_string();
        }
    }
    n
}

/// A parsed clip with its load options applied.
struct Loaded {
    clip: Clip,
    scale: f32,
    skip_frames: usize,
    mass: f32,
    height: f32,
}

/// Parses a file and applies its load options (the manifest's, else: skip an added rest pose,
/// estimate the unit, 70 kg / 1.78 m).
fn load(
    path: &Path,
    bytes: &[u8],
    manifest: Option<&Manifest>,
    entry: Option<&ClipEntry>,
) -> Result<Loaded, String> {
    let mut clip = bvh::parse(bytes).map_err(|e| format!("{}: {e}", path.display()))?;
    let (mut opts, (mass, height)) = match (manifest, entry) {
        (Some(m), Some(e)) => (m.load_options(e), m.subject(e)),
        _ => (LoadOptions::default(), (DEFAULT_MASS, DEFAULT_HEIGHT)),
    };
    let skip_given = entry.is_some_and(|e| e.skip_frames.is_some())
        || manifest.is_some_and(|m| m.defaults.skip_frames.is_some());
    if !skip_given && clip.starts_with_rest_pose() {
        opts.skip_frames = 1;
    }
    if opts.skip_frames >= clip.frames() {
        return Err(format!(
            "{}: skip_frames {} leaves no frames of {}",
            path.display(),
            opts.skip_frames,
            clip.frames()
        ));
    }
    let scale = clip.apply(&opts);
    Ok(Loaded {
        clip,
        scale,
        skip_frames: opts.skip_frames,
        mass,
        height,
    })
}

/// Parses and analyses one file; `entry` is its manifest entry (of `manifest`), if any. The
/// error is one line naming the file (and the line of a format error, or the manifest entry at
/// fault).
pub fn prepare(
    path: &Path,
    bytes: &[u8],
    hash: String,
    manifest: Option<&Manifest>,
    entry: Option<&ClipEntry>,
    detector: &dyn Detector,
) -> Result<Prepared, String> {
    let Loaded {
        clip,
        scale,
        skip_frames,
        mass,
        height,
    } = load(path, bytes, manifest, entry)?;
    let (motion, motion_labelled) = match entry.and_then(|e| e.motion) {
        Some(m) => (m, true),
        None => (detector.motion_type(&clip), false),
    };
    let name = clip_name(path);
    let source = entry
        .and_then(|e| e.source.as_ref())
        .map(|s| s.to_string_lossy().into_owned());
    let body = BodyModel::new(&clip.skeleton, mass, height);
    let (_, local, headings) = momentum::clip_momenta(&body, &clip);
    let (j, dt) = (clip.joints(), clip.frame_time);
    let base = source
        .as_deref()
        .map_or(name.clone(), |s| clip_name(Path::new(s)));
    let ctx = EventContext {
        clip: &clip,
        local: &local,
        motion,
        base: &base,
        truth: Default::default(),
    };
    let (search, min_score) = manifest.map_or((PushSearch::Detect, None), |m| m.push_search(entry));
    let events = match entry.filter(|e| !e.perturbations.is_empty()) {
        Some(e) => labelled_events(&ctx, e, path)?,
        None if source.is_none() && search == PushSearch::Detect => {
            detected_events(&ctx, detector, &body, min_score)
        }
        None => Vec::new(),
    };
    let samples = momentum::resample(&local, j, dt, 0.0, SAMPLE_INTERVAL, usize::MAX);
    let yaws = sample_yaws(&headings, samples.len(), dt);
    let skeleton_json = serde_json::to_string(&*clip.skeleton).map_err(|e| e.to_string())?;
    let reference_bvh = hierarchy_text(&clip);
    Ok(Prepared {
        path: path.to_path_buf(),
        name,
        hash,
        topology: clip.skeleton.topology_id(),
        skeleton_json,
        reference_bvh,
        scale,
        skip_frames,
        mass,
        height,
        motion,
        motion_labelled,
        source,
        momenta: samples,
        headings: yaws,
        events,
        clip,
    })
}

/// Seconds before an event whose motion labels it: what a session's classifier sees of its
/// streamed poses at a push.
pub const EVENT_MOTION_S: f32 = 1.0;

struct EventContext<'a> {
    clip: &'a Clip,
    /// Heading-frame joint momenta, frames × joints.
    local: &'a [Vec3],
    /// The clip's motion type.
    motion: MotionType,
    base: &'a str,
    /// Flight and speed per frame of the clip, made on the first event.
    truth: std::cell::OnceCell<crate::analysis::motion::WindowTruth>,
}

impl EventContext<'_> {
    /// An event's motion type: what the clip shows over the [`EVENT_MOTION_S`] before it
    /// ([`crate::analysis::motion::WindowTruth`]), not the clip's label as a whole. A run take
    /// walking between its runs is pushed as a walk, and a jump's run-up as a walk: that is
    /// the subset a session streaming those poses classifies them into.
    fn motion_at(&self, frame: usize) -> MotionType {
        self.truth
            .get_or_init(|| crate::analysis::motion::WindowTruth::of(self.clip))
            .before(self.motion, frame, EVENT_MOTION_S)
    }

    /// The event-aligned samples: 10 every 1/6 s from the push frame (fewer at the clip's end).
    fn samples(&self, frame: usize) -> Samples {
        let dt = self.clip.frame_time;
        momentum::resample(
            self.local,
            self.clip.joints(),
            dt,
            frame as f32 * dt,
            SAMPLE_INTERVAL,
            SAMPLES_PER_MATCH,
        )
    }

    fn group(&self, frame: usize) -> String {
        format!("{}@{:.3}", self.base, frame as f32 * self.clip.frame_time)
    }
}

fn labelled_events(
    ctx: &EventContext,
    entry: &ClipEntry,
    path: &Path,
) -> Result<Vec<PreparedEvent>, String> {
    let whose = || {
        format!(
            "{}: manifest entry `{}`",
            path.display(),
            entry.path.display()
        )
    };
    let skel = &ctx.clip.skeleton;
    entry
        .perturbations
        .iter()
        .map(|p| {
            if p.frame >= ctx.clip.frames() {
                return Err(format!(
                    "{}: perturbation frame {} is past the clip's {} frames",
                    whose(),
                    p.frame,
                    ctx.clip.frames()
                ));
            }
            if p.exertion.joint(skel).is_none() {
                return Err(format!(
                    "{}: exertion `{}` names no joint of this skeleton ({} joints: {})",
                    whose(),
                    p.exertion,
                    skel.len(),
                    skel.names.join(", ")
                ));
            }
            Ok(PreparedEvent {
                frame: p.frame,
                key: SubsetKey {
                    motion: ctx.motion_at(p.frame),
                    exertion: p.exertion,
                    strength: p.strength,
                    direction: p.direction,
                },
                force: Vec3::from(p.force),
                duration: p.duration,
                impulse: p.impulse,
                labelled: true,
                score: None,
                group: ctx.group(p.frame),
                outcome: entry.outcome,
                momenta: ctx.samples(p.frame),
            })
        })
        .collect()
}

fn detected_events(
    ctx: &EventContext,
    detector: &dyn Detector,
    body: &BodyModel,
    min_score: Option<f32>,
) -> Vec<PreparedEvent> {
    detector
        .perturbations(ctx.clip, body)
        .into_iter()
        .filter(|d| d.frame < ctx.clip.frames() && min_score.is_none_or(|m| d.score >= m))
        .map(|d| PreparedEvent {
            frame: d.frame,
            key: SubsetKey {
                motion: ctx.motion_at(d.frame),
                exertion: d.exertion,
                strength: d.strength,
                direction: d.direction,
            },
            force: d.force,
            duration: d.duration,
            impulse: d.impulse,
            labelled: false,
            score: Some(d.score),
            group: ctx.group(d.frame),
            outcome: None,
            momenta: ctx.samples(d.frame),
        })
        .collect()
}

/// Heading yaw (rad) at each of `n` samples every 1/6 s (nearest frame).
fn sample_yaws(headings: &[Heading], n: usize, dt: f32) -> Vec<f32> {
    (0..n)
        .map(|s| {
            let f = (s as f32 * SAMPLE_INTERVAL / dt).round() as usize;
            headings[f.min(headings.len() - 1)].yaw
        })
        .collect()
}

/// The skeleton as a BVH HIERARCHY block, in metres.
fn hierarchy_text(clip: &Clip) -> String {
    let text = bvh::to_string(&clip.slice(0, 1), 1.0);
    match text.find("MOTION") {
        Some(i) => text[..i].to_string(),
        None => text,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_drop_bvh_extensions() {
        assert_eq!(clip_name(Path::new("a/09_01.bvh")), "09_01");
        assert_eq!(clip_name(Path::new("a/x.BVH.gz")), "x");
        assert_eq!(clip_name(Path::new("a/x.txt")), "x.txt");
    }
}
