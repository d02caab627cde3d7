//! Perturbation detection: the frames where an external force acts, from the second derivative
//! of the whole-body centre of mass (the paper's section IV), with estimated force features.
//!
//! Method, per clip (metres, any frame rate, any skeleton the role solver maps):
//! 1. The COM per frame from the body model ([`crate::physics::momentum::whole_body`]), smoothed with a Gaussian
//!    of [`DetectorConfig::smoothing`] seconds, differentiated twice. The horizontal part of its
//!    acceleration feeds one of four statistics ([`Statistic`]):
//!    - `ComAcceleration` (the default): |a_xz| itself;
//!    - `Cyclic`: the distance of a_xz (heading frame) from the same phase of the neighbouring
//!      gait cycles ([`super::cyclic`]; stride period from the feet of the solved roles, locally
//!      over [`DetectorConfig::period_span`] s, searched in a range scaled by √(leg/g));
//!    - `Jump`: the same comparison applied to the jump of a_xz at each frame
//!      ([`super::jump`]: straight-line extrapolations from [`DetectorConfig::jump_window`] s
//!      either side; a push switches a force on within a frame, gait ramps its forces);
//!    - `JumpAndCycle` (the sensitive setting until 2026-12-24): the smaller of the jump and the
//!      largest cyclic residual over the following jump window: a push starts abruptly *and*
//!      leaves the cycle, a touchdown starts abruptly but comes back every stride;
//!    - `Unexplained`: the part no ground force inside the support polygon explains
//!      ([`super::support`]);
//!    - `Impulse` ([`DetectorConfig::sensitive`]): the cyclic comparison applied to the mean
//!      of a_xz over the [`DetectorConfig::push_window`] starting at each frame. A constant
//!      force of that length adds its whole velocity change to the window's mean, while the
//!      frame-to-frame jitter of a twice-differentiated capture averages out (a matched filter;
//!      it peaks where the push starts).
//! 2. The clip's own noise: median and 1.4826·MAD of the statistic over the clip, edges excluded
//!    (one-sided differences and the truncated kernel make the first and last
//!    [`DetectorConfig::edge`] seconds unreliable). The score of a frame is its robust z-score.
//! 3. A detection is a local maximum with score ≥ [`DetectorConfig::min_score`] and statistic ≥
//!    [`DetectorConfig::min_accel`] (an absolute floor: a short clip of steady walking has a
//!    tiny MAD), at least [`DetectorConfig::refractory`] seconds after the previous one. In a
//!    window ([`detect_window`]) the earliest candidate within the refractory time before the
//!    strongest that reaches [`DetectorConfig::earliest_share`] of it is taken (a push's end
//!    jumps as far as its start).
//! 4. The push lands at the peak of a jump statistic, else at the peak's onset: its steepest
//!    rise within the run above half its height before it.
//! 5. Features over the peak (above half its height, widened by the smoothing, at most
//!    ±[`DetectorConfig::window`] s): Δv of the COM in the heading frame of the peak frame
//!    (→ direction); the impulse m·|Δv_xz| (N·s, → strength); the struck segment: of the
//!    exertion joints of the solved roles ([`exertion_joint`]), the one whose own velocity
//!    change along Δv is largest.
//!
//! Nothing here is a skeleton's constant: feet and exertion joints come from
//! [`crate::mocap::roles::solve`], the stride range from the leg length; accelerations (m/s²)
//! need no scaling, bodies of any size that move alike (equal Froude number) accelerate alike.
//!
//! Measured (`recoil simulate-pushes --preset sample --seed 1|2 --physical`, then
//! `recoil detector-eval`; tuned on seed 1 over the tuning half of the base clips, figures on
//! seed 2 over the held-out half; push frame ±2 frames / within the push; false alarms on the
//! part's clean CMU and LAFAN1 walks and runs, 2.0 and 1.6 minutes):
//!
//! | setting | part | A | B | C | false alarms |
//! |---|---|---|---|---|---|
//! | default | tune | 0 / 0 % | 4 / 4 % | 38 / 38 % | 1.0 /min |
//! | default | held out | 0 / 2 % | 2 / 2 % | 41 / 43 % | 2.5 /min |
//! | sensitive (`Impulse`, 4 copies) | tune | 8 / 14 % | 52 / 54 % | 60 / 62 % | 4.5 /min |
//! | sensitive | held out | 7 / 13 % | 32 / 32 % | 55 / 57 % | 5.0 /min |
//! | `Impulse`, 8 copies | tune | 12 / 18 % | 52 / 54 % | 62 / 63 % | 7.0 /min |
//! | `Impulse`, 8 copies | held out | 9 / 16 % | 36 / 39 % | 50 / 52 % | 8.1 /min |
//! | `JumpAndCycle` (sensitive before) | tune | 10 / 14 % | 37 / 50 % | 60 / 65 % | 6.0 /min |
//! | `JumpAndCycle` | held out | 2 / 11 % | 23 / 25 % | 39 / 57 % | 8.1 /min |
//!
//! (Measured on 2026-12-24 on the physical set, `docs/physical-reactions.md`. The sensitive
//! setting's window, smoothing and thresholds were compared on the tuning part only: windows of
//! 0.067 / 0.1 / 0.15 s, smoothing 0 / 0.025 / 0.04 s, z ≥ 5 / 6 / 8, 2 / 4 / 6 / 8 cycle
//! copies; 0.1 s, 0.025 s and 6 were best or as good, and 4 copies found as many pushes with
//! fewer false alarms.) The targets (≥ 90 % of B and C and ≥ 60 % of A at ±2 frames, ≤ 0.5 false
//! alarms a minute) are not met. Per motion (sensitive, held out): walks A 19 %, B 50 %, C 79 %;
//! runs A 0 %, B 7 %, C 21 %; jumps A 0 %, B 38 %, C 62 % (`JumpAndCycle`: walks B 29 %, C 50 %;
//! runs B 21 %, C 50 %; jumps B 19 %, C 19 %), so runs lose what walks and jumps gain. What stands
//! in the way: strength A is 1.3 m/s² for 0.1 s, below the stride-to-stride variation of gait's
//! own acceleration; in the simulated LAFAN1 runs (30 Hz) the COM gains half to two thirds of J/m
//! over the push (the stance leg resists), the window holds one clean stride before the push,
//! and the base clip's own spread puts the z ≥ 6 floor above a B push; an irregular LAFAN1 run
//! (run2_subject4_run2) changes its stride often enough that its touchdowns are not cancelled
//! by the neighbouring cycles (most of the false alarms); single jumps have no cycle at all. No
//! setting of the newer statistics finds more pushes at the default's false-alarm rate (`Impulse`
//! at z ≥ 8 over 2 m/s² finds B 25 %, C 60 % of the tuning part, but at 2.5 false alarms a minute
//! against the default's 1.0), so the default stays |a_xz| with its 3.6 m/s² floor (clean CMU
//! walks and runs ≤ 3.0 m/s², LAFAN1 walks ≤ 3.49 m/s²; tests/foundation_analysis.rs).

mod features;
mod signals;

use glam::Vec3;
use serde::Serialize;

use super::signal::median_mad;
use crate::mocap::Clip;
use crate::physics::body::BodyModel;
use signals::{Signals, signals};

pub use features::exertion_joint;

/// Which per-frame statistic the detector thresholds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Statistic {
    /// |a_xz| of the smoothed COM: simple, but gait's own braking and propulsion reach it.
    ComAcceleration,
    /// The part of |a_xz| that no ground force inside the support polygon explains
    /// ([`super::support::unexplained_acceleration`]).
    Unexplained,
    /// How far the COM acceleration (heading frame) is from the same phase of the neighbouring
    /// gait cycles ([`super::cyclic::residual`]); |a_xz| when the motion shows no cycle.
    Cyclic,
    /// The jump of the COM acceleration at a frame ([`super::jump::jumps`]), compared with
    /// the same phase of the neighbouring gait cycles when the motion has any.
    Jump,
    /// The smaller of [`Statistic::Jump`] and the largest [`Statistic::Cyclic`] residual over
    /// the following `jump_window`: a push both starts abruptly and leaves the gait's cycle.
    JumpAndCycle,
    /// The mean acceleration (heading frame) over the `push_window` starting at a frame, its
    /// distance from the same window at the same phase of the neighbouring gait cycles: the
    /// velocity change a push of that length adds, which the cycle does not (a matched filter
    /// for a constant force; it peaks where the push starts).
    Impulse,
}

impl Statistic {
    /// Whether the statistic peaks where the push lands (a jump) rather than in its middle.
    pub fn peaks_at_onset(self) -> bool {
        matches!(
            self,
            Statistic::Jump | Statistic::JumpAndCycle | Statistic::Impulse
        )
    }
}

/// Tuning of the detector; [`Default`] holds the documented values.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct DetectorConfig {
    /// The statistic thresholded.
    pub statistic: Statistic,
    /// Gaussian smoothing of the COM (s).
    pub smoothing: f32,
    /// Seconds at each end of a clip where no detection is made and no noise is measured.
    pub edge: f32,
    /// Least robust z-score of a detection.
    pub min_score: f32,
    /// Least value of the statistic at a detection (m/s²). Accelerations need no scaling to
    /// the body: gaits of dynamically similar bodies (equal Froude number) accelerate alike.
    pub min_accel: f32,
    /// Least time between two detections (s).
    pub refractory: f32,
    /// Largest half-width (s) of the window over which Δv is measured (the window is the
    /// statistic's peak above half its height, widened by `smoothing` on each side).
    pub window: f32,
    /// Range of stride periods searched ([`Statistic::Cyclic`]), in units of √(leg/g).
    pub stride_range: (f32, f32),
    /// Time shift searched either side of each cycle copy, as a share of the stride.
    pub cycle_shift: f32,
    /// How many cycle copies are compared, nearest first (see [`super::cyclic::residual`]).
    pub cycle_copies: usize,
    /// Frames each side of a jump are fitted over this many seconds ([`Statistic::Jump`]).
    pub jump_window: f32,
    /// Length (s) of the stretches over which the stride period is estimated locally.
    pub period_span: f32,
    /// Of the candidates up to `refractory` before the strongest one in a window, the earliest
    /// that reaches this share of its statistic is the push (a push's end jumps as far as its
    /// start, the other way).
    pub earliest_share: f32,
    /// Length (s) of the window [`Statistic::Impulse`] averages the acceleration over.
    pub push_window: f32,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            statistic: Statistic::ComAcceleration,
            smoothing: 0.05,
            edge: 0.25,
            min_score: 5.0,
            min_accel: 3.6,
            refractory: 1.0,
            window: 0.15,
            stride_range: (1.3, 7.0),
            cycle_shift: 0.05,
            cycle_copies: 8,
            jump_window: 0.1,
            period_span: 4.0,
            earliest_share: 0.6,
            push_window: 0.1,
        }
    }
}

impl DetectorConfig {
    /// The sensitive setting: [`Statistic::Impulse`] over 0.1 s against the 4 nearest cycle
    /// copies, on a lightly smoothed COM (σ 0.025 s), robust z ≥ 6 and a 0.8 m/s² floor. It
    /// finds about half the B and C pushes of the simulated set but raises 4–5 false alarms per
    /// minute on clean gait (see the module documentation), so it reads labelled windows and is
    /// not the default.
    pub fn sensitive() -> Self {
        Self {
            statistic: Statistic::Impulse,
            cycle_copies: 4,
            smoothing: 0.025,
            min_score: 6.0,
            min_accel: 0.8,
            ..Self::default()
        }
    }
}

/// The noise level of the detection statistic: median and robust standard deviation (m/s²),
/// and the motion's stride period (s) when it has one.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct NoiseLevel {
    pub median: f32,
    pub sigma: f32,
    pub period: Option<f32>,
}

/// One detected perturbation and its estimated force features.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Detection {
    /// Frame where the push lands: the onset of the statistic's peak (its steepest rise, in
    /// the run of frames above half the peak's height before it).
    pub frame: usize,
    /// Its time (s) from the clip's first frame.
    pub time: f32,
    /// Frame of the statistic's peak (the middle of a short push).
    pub peak_frame: usize,
    /// Robust z-score of the peak against the clip's noise.
    pub score: f32,
    /// Horizontal COM acceleration at the peak (m/s²).
    pub accel: f32,
    /// The thresholded statistic at the peak (m/s²; see [`Statistic`]).
    pub statistic: f32,
    /// Where the force comes from (heading frame of the peak frame).
    pub direction: crate::labels::Direction,
    /// m·|Δv_xz| (N·s).
    pub impulse: f32,
    pub strength: crate::labels::Strength,
    /// The segment most likely struck.
    pub exertion: crate::labels::Exertion,
    /// COM velocity change over the window (m/s, heading frame: +Z forward, +X left).
    pub delta_v: Vec3,
    /// Estimated push duration (s): the width of the statistic's peak at half its height
    /// (at least one frame; widened by the smoothing, so an upper estimate for short pushes).
    pub duration: f32,
    /// Estimated mean horizontal force (N, heading frame): m·Δv_xz / duration.
    pub force: Vec3,
}

/// Frames `[lo, hi)` away from the edges.
pub(super) fn interior(frames: usize, dt: f32, cfg: &DetectorConfig) -> (usize, usize) {
    let e = (cfg.edge / dt).ceil() as usize;
    (e.min(frames), frames.saturating_sub(e).max(e.min(frames)))
}

/// The noise level of a clip (the statistic's median and robust spread, edges excluded); `None`
/// when the clip is too short to have an interior.
pub fn noise_level(clip: &Clip, body: &BodyModel, cfg: &DetectorConfig) -> Option<NoiseLevel> {
    let s = signals(clip, body, cfg, None);
    noise_of(&s, clip.frame_time, cfg)
}

fn noise_of(s: &Signals, dt: f32, cfg: &DetectorConfig) -> Option<NoiseLevel> {
    let accel = &s.accel;
    let (lo, hi) = interior(accel.len(), dt, cfg);
    if hi <= lo + 2 {
        return None;
    }
    let (median, sigma) = median_mad(&accel[lo..hi]);
    Some(NoiseLevel {
        median,
        sigma: sigma.max(1e-3),
        period: s.period,
    })
}

/// Every perturbation of a clip, with the default configuration.
pub fn detect(clip: &Clip, body: &BodyModel) -> Vec<Detection> {
    detect_with(clip, body, &DetectorConfig::default())
}

/// Every perturbation of a clip (metres), in time order.
pub fn detect_with(clip: &Clip, body: &BodyModel, cfg: &DetectorConfig) -> Vec<Detection> {
    let s = signals(clip, body, cfg, None);
    let Some(noise) = noise_of(&s, clip.frame_time, cfg) else {
        return Vec::new();
    };
    let mut out: Vec<Detection> = Vec::new();
    for f in candidates(&s.accel, clip.frame_time, cfg, &noise) {
        let det = features::features_at(clip, body, cfg, &s, &noise, f);
        match out.last_mut() {
            Some(prev) if det.time - prev.time < cfg.refractory => {
                if det.score > prev.score {
                    *prev = det;
                }
            }
            _ => out.push(det),
        }
    }
    out
}

/// The strongest perturbation in one window of pose history (the engine's recent frames, the
/// push simulation's output), or `None`. `noise` is the level measured on a longer stretch of
/// the same motion when there is one (a 1–2 s window says little about its own noise); without
/// it the window's own is used.
pub fn detect_window(
    window: &Clip,
    body: &BodyModel,
    cfg: &DetectorConfig,
    noise: Option<NoiseLevel>,
) -> Option<Detection> {
    let s = signals(window, body, cfg, noise.and_then(|n| n.period));
    let noise = noise.or_else(|| noise_of(&s, window.frame_time, cfg))?;
    let c = candidates(&s.accel, window.frame_time, cfg, &noise);
    let best = *c
        .iter()
        .max_by(|a, b| s.accel[**a].total_cmp(&s.accel[**b]))?;
    let reach = (cfg.refractory / window.frame_time).round() as usize;
    let first = c
        .into_iter()
        .find(|&f| f + reach >= best && s.accel[f] >= cfg.earliest_share * s.accel[best])
        .unwrap_or(best);
    Some(features::features_at(window, body, cfg, &s, &noise, first))
}

/// Local maxima of the statistic that pass both thresholds, edges excluded.
fn candidates(accel: &[f32], dt: f32, cfg: &DetectorConfig, noise: &NoiseLevel) -> Vec<usize> {
    let (lo, hi) = interior(accel.len(), dt, cfg);
    (lo.max(1)..hi.min(accel.len().saturating_sub(1)))
        .filter(|&f| {
            let a = accel[f];
            a >= accel[f - 1]
                && a > accel[f + 1]
                && a >= cfg.min_accel
                && (a - noise.median) / noise.sigma >= cfg.min_score
        })
        .collect()
}

/// The per-frame series behind a detection, for reports and plots: |a_xz| of the smoothed COM
/// and the thresholded statistic (m/s²), and the stride period used (s).
pub fn trace(
    clip: &Clip,
    body: &BodyModel,
    cfg: &DetectorConfig,
    period: Option<f32>,
) -> (Vec<f32>, Vec<f32>, Option<f32>) {
    let s = signals(clip, body, cfg, period);
    (s.com_accel, s.accel, s.period)
}
