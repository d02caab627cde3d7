//! Perturbation detection: the frames where an external force acts, from the second derivative
//! of the whole-body centre of mass (the paper's section IV), with estimated force features.
//!
//! (Method and measured figures: rewritten below once re-measured.)

mod features;

use glam::Vec3;
use serde::Serialize;

use super::cyclic;
use super::signal::{derivative, horizontal, median_mad, smooth};
use super::support::unexplained_acceleration;
use crate::mocap::Clip;
use crate::mocap::kinematics::{self, GlobalPoses, Heading};
use crate::mocap::names::Role;
use crate::mocap::roles::{self, RoleMap};
use crate::physics::{body::BodyModel, momentum};

pub use features::exertion_joint;

/// Standard gravity (m/s²), the unit of the leg-length time scale √(leg/g).
const G: f32 = 9.81;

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
}

impl Statistic {
    /// Whether the statistic peaks where the push lands (a jump) rather than in its middle.
    pub fn peaks_at_onset(self) -> bool {
        matches!(self, Statistic::Jump | Statistic::JumpAndCycle)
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
    /// Frames each side of a jump are fitted over this many seconds ([`Statistic::Jump`]).
    pub jump_window: f32,
    /// Length (s) of the stretches over which the stride period is estimated locally.
    pub period_span: f32,
    /// Of the candidates up to `refractory` before the strongest one in a window, the earliest
    /// that reaches this share of its statistic is the push (a push's end jumps as far as its
    /// start, the other way).
    pub earliest_share: f32,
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
            jump_window: 0.1,
            period_span: 4.0,
            earliest_share: 0.6,
        }
    }
}

impl DetectorConfig {
    /// The sensitive setting: [`Statistic::JumpAndCycle`] on a lightly smoothed COM (σ 0.025 s),
    /// robust z ≥ 6 and a 0.8 m/s² floor. It finds most B and C pushes of the simulated set but
    /// raises 6–8 false alarms per minute on clean gait (see the module documentation), so it
    /// reads labelled windows and is not the default.
    pub fn sensitive() -> Self {
        Self {
            statistic: Statistic::JumpAndCycle,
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

/// The per-frame signals the detector works on.
struct Signals {
    poses: GlobalPoses,
    roles: RoleMap,
    headings: Vec<Heading>,
    velocity: Vec<Vec3>,
    /// |a_xz| of the smoothed COM (m/s²).
    com_accel: Vec<f32>,
    /// The thresholded statistic (m/s²).
    accel: Vec<f32>,
    /// The stride period (s) used by [`Statistic::Cyclic`].
    period: Option<f32>,
}

/// Leg length (m) of a clip's skeleton from its roles; the adult figure of the shared captures
/// when no leg is found.
fn leg_of(clip: &Clip, roles: &RoleMap) -> f32 {
    roles.leg_length(&clip.skeleton).unwrap_or(0.85)
}

/// The feet's heights per frame (one series per foot joint of the roles).
fn foot_heights(clip: &Clip, poses: &GlobalPoses, roles: &RoleMap) -> Vec<Vec<f32>> {
    (0..clip.skeleton.len())
        .filter(|&j| roles.roles[j].0 == Role::Foot)
        .map(|j| (0..poses.frames()).map(|f| poses.position(f, j).y).collect())
        .collect()
}

/// Stride periods (s) searched, from the leg length.
fn stride_lags(clip: &Clip, roles: &RoleMap, cfg: &DetectorConfig) -> (f32, f32) {
    let unit = (leg_of(clip, roles) / G).sqrt();
    (cfg.stride_range.0 * unit, cfg.stride_range.1 * unit)
}

/// The stride period (s) per frame: local estimates ([`cyclic::local_periods`]), and where
/// there is none, `fallback` (a longer stretch's figure) or the whole clip's.
fn periods_of(
    clip: &Clip,
    poses: &GlobalPoses,
    roles: &RoleMap,
    cfg: &DetectorConfig,
    fallback: Option<f32>,
) -> (Vec<Option<f32>>, Option<f32>) {
    let feet = foot_heights(clip, poses, roles);
    let lags = stride_lags(clip, roles, cfg);
    let whole = cyclic::stride_period(&feet, clip.frame_time, lags);
    let local = cyclic::local_periods(&feet, clip.frame_time, lags, cfg.period_span);
    let fill = whole.or(fallback);
    let per: Vec<Option<f32>> = local.into_iter().map(|p| p.or(fill)).collect();
    let per = if per.len() == poses.frames() { per } else { vec![fill; poses.frames()] };
    (per, whole)
}

fn signals(clip: &Clip, body: &BodyModel, cfg: &DetectorConfig, period: Option<f32>) -> Signals {
    let dt = clip.frame_time;
    let poses = kinematics::forward_kinematics(clip);
    let roles = roles::solve(&clip.skeleton);
    let headings = kinematics::headings(&clip.skeleton, &poses);
    let com = smooth(&momentum::whole_body(body, &poses, dt).com, dt, cfg.smoothing);
    let velocity = derivative(&com, dt);
    let acc3 = derivative(&velocity, dt);
    let com_accel: Vec<f32> = acc3.iter().map(|a| horizontal(*a).length()).collect();
    let mut used_period = None;
    let accel = match cfg.statistic {
        Statistic::ComAcceleration => com_accel.clone(),
        Statistic::Unexplained => unexplained_acceleration(clip, &poses, &com, &acc3),
        stat => {
            let (per, whole) = periods_of(clip, &poses, &roles, cfg, period);
            used_period = whole;
            let local: Vec<Vec3> =
                acc3.iter().zip(&headings).map(|(a, h)| h.to_local_dir(*a)).collect();
            let w = (cfg.jump_window / dt).round() as usize;
            let valid = interior(local.len(), dt, cfg);
            let cyc = || cyclic::residual(&local, dt, &per, cfg.cycle_shift, valid);
            let jump = || {
                let j = super::jump::jumps(&local, w);
                cyclic::residual(&j, dt, &per, cfg.cycle_shift, valid)
            };
            match stat {
                Statistic::Cyclic => cyc(),
                Statistic::Jump => jump(),
                _ => {
                    let c = cyc();
                    let ahead = |t: usize| c[t..(t + w + 1).min(c.len())].iter().copied().fold(0.0, f32::max);
                    jump().iter().enumerate().map(|(t, j)| j.min(ahead(t))).collect()
                }
            }
        }
    };
    Signals {
        poses,
        roles,
        headings,
        velocity,
        com_accel,
        accel,
        period: used_period,
    }
}

/// Frames `[lo, hi)` away from the edges.
fn interior(frames: usize, dt: f32, cfg: &DetectorConfig) -> (usize, usize) {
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
    let best = *c.iter().max_by(|a, b| s.accel[**a].total_cmp(&s.accel[**b]))?;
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
