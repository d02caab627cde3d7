//! How the project's perturbation detector ([`crate::analysis::perturbation`]) reads simulated
//! pushes: hit rate of the push frame and confusion of direction and strength.

use crate::analysis::perturbation::{self, DetectorConfig, NoiseLevel};
use crate::labels::{Direction, Strength};
use crate::mocap::Clip;
use crate::physics::body::BodyModel;

/// Frames either side of the labelled push frame that still count as a hit.
pub const HIT_TOLERANCE: usize = 2;

/// One labelled window and what the detector made of it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outcome {
    pub label_frame: usize,
    pub label_direction: Direction,
    pub label_strength: Strength,
    /// Detected frame, direction and strength (None: nothing detected).
    pub detected: Option<(usize, Direction, Strength)>,
    /// Frames the push lasts (the detector's peak falls within it, not at its start).
    pub push_frames: usize,
}

impl Outcome {
    /// Within ±[`HIT_TOLERANCE`] frames of the labelled (start) frame.
    pub fn hit(&self) -> bool {
        self.detected
            .is_some_and(|(f, _, _)| f.abs_diff(self.label_frame) <= HIT_TOLERANCE)
    }
    /// Within the push, widened by ±[`HIT_TOLERANCE`] frames.
    pub fn hit_during(&self) -> bool {
        self.detected.is_some_and(|(f, _, _)| {
            f + HIT_TOLERANCE >= self.label_frame
                && f <= self.label_frame + self.push_frames + HIT_TOLERANCE
        })
    }
}

/// Runs the detector (default configuration) on one simulated window: its strongest
/// detection, against the window's own noise.
pub fn detect(
    clip: &Clip,
    body: &BodyModel,
    label_frame: usize,
    label: (Direction, Strength),
    push_frames: usize,
) -> Outcome {
    let cfg = DetectorConfig::default();
    detect_with(clip, body, (&cfg, None), label_frame, label, push_frames)
}

/// [`detect`] with a given detector configuration and, optionally, the noise level of the
/// base clip (a longer stretch of the same motion than the window).
pub fn detect_with(
    clip: &Clip,
    body: &BodyModel,
    (cfg, noise): (&DetectorConfig, Option<NoiseLevel>),
    label_frame: usize,
    label: (Direction, Strength),
    push_frames: usize,
) -> Outcome {
    let det = perturbation::detect_window(clip, body, cfg, noise);
    Outcome {
        label_frame,
        label_direction: label.0,
        label_strength: label.1,
        detected: det.map(|d| (d.frame, d.direction, d.strength)),
        push_frames,
    }
}

/// Summary over many outcomes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Summary {
    pub total: usize,
    pub detected: usize,
    pub hits: usize,
    pub hits_during: usize,
    /// `direction[label][estimate]`, over windows with a detection within the push.
    pub direction: [[usize; 4]; 4],
    /// `strength[label][estimate]`, same windows.
    pub strength: [[usize; 3]; 3],
}

/// Tallies outcomes.
pub fn summarise(outcomes: &[Outcome]) -> Summary {
    let mut s = Summary {
        total: outcomes.len(),
        ..Summary::default()
    };
    for o in outcomes {
        let Some((_, d, st)) = o.detected else {
            continue;
        };
        s.detected += 1;
        s.hits += o.hit() as usize;
        if o.hit_during() {
            s.hits_during += 1;
            s.direction[o.label_direction.index()][d.index()] += 1;
            s.strength[o.label_strength.index()][st.index()] += 1;
        }
    }
    s
}

impl Summary {
    /// One line: detected, hit at the push start, hit within the push (counts and percent).
    pub fn rates_line(&self) -> String {
        let pct = |n: usize| 100.0 * n as f32 / self.total.max(1) as f32;
        format!(
            "{} windows: detected {:.0} %, at the push frame ±{HIT_TOLERANCE} {:.0} %, within the push {:.0} %",
            self.total,
            pct(self.detected),
            pct(self.hits),
            pct(self.hits_during)
        )
    }

    /// A Markdown report: rates and both confusion tables (rows: label, columns: estimate).
    pub fn to_markdown(&self) -> String {
        let pct = |n: usize| 100.0 * n as f32 / self.total.max(1) as f32;
        let mut out = format!(
            "windows {}, detected {} ({:.0} %), push frame ±{HIT_TOLERANCE} frames {} ({:.0} %), \
             within the push ±{HIT_TOLERANCE} frames {} ({:.0} %)\n\n",
            self.total,
            self.detected,
            pct(self.detected),
            self.hits,
            pct(self.hits),
            self.hits_during,
            pct(self.hits_during)
        );
        out += "| direction label \\ estimate | front | back | left | right |\n|---|---|---|---|---|\n";
        for d in Direction::ALL {
            let r = self.direction[d.index()];
            out += &format!("| {d} | {} | {} | {} | {} |\n", r[0], r[1], r[2], r[3]);
        }
        out += "\n| strength label \\ estimate | a | b | c |\n|---|---|---|---|\n";
        for s in Strength::ALL {
            let r = self.strength[s.index()];
            out += &format!("| {s} | {} | {} | {} |\n", r[0], r[1], r[2]);
        }
        out
    }
}

/// The detector's hold-out split of a manifest's base clips: within each family (the first
/// path component) and motion type, clips alternate in manifest order between the tuning part
/// (even places) and the held-out part (odd places). Returns the held-out paths. Clips the
/// manifest itself holds out (whole families kept for evaluation) and clips with no motion
/// type are in neither part.
pub fn held_out_clips(
    m: &crate::mocap::manifest::Manifest,
) -> std::collections::HashSet<std::path::PathBuf> {
    let mut seen: std::collections::HashMap<(String, crate::labels::MotionType), usize> =
        Default::default();
    let mut out = std::collections::HashSet::new();
    for e in m.clips.iter().filter(|e| !e.held_out) {
        let Some(motion) = e.motion else { continue };
        let family = e.path.components().next().map_or(String::new(), |c| {
            c.as_os_str().to_string_lossy().into_owned()
        });
        let k = seen.entry((family, motion)).or_default();
        if *k % 2 == 1 {
            out.insert(e.path.clone());
        }
        *k += 1;
    }
    out
}

/// Whether a base clip is a clean walk or run for the false-alarm count: a CMU or LAFAN1 walk
/// or run that is not a push or stumble take.
pub fn is_clean_gait(e: &crate::mocap::manifest::ClipEntry) -> bool {
    use crate::labels::MotionType;
    let p = e.path.to_string_lossy().to_lowercase();
    matches!(e.motion, Some(MotionType::Walk | MotionType::Run))
        && (p.starts_with("cmu/") || p.starts_with("lafan1/"))
        && !p.contains("push")
        && !p.contains("stumble")
}
