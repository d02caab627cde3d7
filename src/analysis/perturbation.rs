//! Perturbation detection: the frames where an external force acts, from the second derivative
//! of the whole-body centre of mass (the paper's section IV), with estimated force features.
//!
//! Method, per clip (metres, any frame rate):
//! 1. The COM per frame from the body model ([`momentum::whole_body`]), smoothed with a Gaussian
//!    of [`DetectorConfig::smoothing`] seconds (capture noise grows twice with each derivative),
//!    then differentiated twice. The statistic is the horizontal acceleration |a_xz|: gravity and
//!    the vertical bounce of gait do not enter it, and an external push is mostly horizontal.
//! 2. The clip's own noise: median and 1.4826·MAD of the statistic over the clip, edges excluded
//!    (one-sided differences and the truncated kernel make the first and last
//!    [`DetectorConfig::edge`] seconds unreliable). The score of a frame is its robust z-score.
//! 3. A detection is a local maximum with score ≥ [`DetectorConfig::min_score`] and |a_xz| ≥
//!    [`DetectorConfig::min_accel`] (an absolute floor: a short clip of steady walking has a
//!    tiny MAD), at least [`DetectorConfig::refractory`] seconds after the previous one (a push
//!    and the recovery steps it causes count once).
//! 4. The push lands at the peak's onset: its steepest rise within the run above half its height
//!    before it (for a short push smoothed by the Gaussian, its start; the peak is its middle).
//! 5. Features over the peak (above half its height, widened by the smoothing, at most
//!    ±[`DetectorConfig::window`] s): Δv of the COM, in the heading
//!    frame of the peak frame (→ [`Direction`]); the impulse m·|Δv_xz| (N·s, → [`Strength`]); the
//!    struck segment: of the exertion joints (back, waist, shoulders), the one whose own velocity
//!    change along Δv is largest (the struck part moves first and most).
//!
//! Defaults come from the shared captures (σ = 0.05 s, edges excluded): on the clean CMU walks
//! and runs |a_xz| never exceeds 3.0 m/s² (robust z ≤ 4.8); on the LAFAN1 walks the highest peak
//! is 3.49 m/s² (z 6.3, walk2_subject1), the closest clean case to the 3.6 floor; LAFAN1's push
//! takes reach 4–7.5 m/s². Sensitivity, measured by adding shoves of 0.1 s to clean walks and
//! runs (tests/foundation_analysis.rs): about half are found at Δv ≈ 0.6 m/s (42 N·s for
//! 70 kg), most above 0.9 m/s, almost none under 0.4 m/s — gait's own braking and propulsion
//! hide the weaker pushes of strength A and B. Every shove found got its true direction.

use glam::Vec3;
use serde::Serialize;

use super::signal::{derivative, horizontal, median_mad, smooth};
use super::support::unexplained_acceleration;
use crate::labels::{Direction, Exertion, Strength};
use crate::mocap::Clip;
use crate::mocap::kinematics::{self, GlobalPoses, Heading};
use crate::physics::{body::BodyModel, momentum};

/// Which per-frame statistic the detector thresholds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Statistic {
    /// |a_xz| of the smoothed COM: simple, but gait's own braking and propulsion reach it.
    ComAcceleration,
    /// The part of |a_xz| that no ground force inside the support polygon explains
    /// ([`super::support::unexplained_acceleration`]). Experimental, not the default: gait's own
    /// accelerations drop out (clean CMU walks 0, LAFAN1 walks ≤ 1.9 m/s²), but flight phases
    /// of runs keep 3.7–5.3 m/s² of smoothing blur and model error, and on synthetic shoves it
    /// was not more sensitive than [`Statistic::ComAcceleration`] at a like false-alarm rate.
    Unexplained,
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
    /// Least horizontal COM acceleration of a detection (m/s²).
    pub min_accel: f32,
    /// Least time between two detections (s).
    pub refractory: f32,
    /// Largest half-width (s) of the window over which Δv is measured (the window is the
    /// acceleration peak above half its height, widened by `smoothing` on each side).
    pub window: f32,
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
        }
    }
}

/// The noise level of the detection statistic: median and robust standard deviation of the
/// horizontal COM acceleration (m/s²).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct NoiseLevel {
    pub median: f32,
    pub sigma: f32,
}

/// One detected perturbation and its estimated force features.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Detection {
    /// Frame where the push lands: the onset of the acceleration peak (its steepest rise, in the
    /// run of frames above half the peak's height before it).
    pub frame: usize,
    /// Its time (s) from the clip's first frame.
    pub time: f32,
    /// Frame of the peak horizontal COM acceleration (the middle of a short push).
    pub peak_frame: usize,
    /// Robust z-score of the peak against the clip's noise.
    pub score: f32,
    /// Horizontal COM acceleration at the peak (m/s²).
    pub accel: f32,
    /// The thresholded statistic at the peak (m/s²; see [`Statistic`]).
    pub statistic: f32,
    /// Where the force comes from (heading frame of the peak frame).
    pub direction: Direction,
    /// m·|Δv_xz| (N·s).
    pub impulse: f32,
    pub strength: Strength,
    /// The segment most likely struck.
    pub exertion: Exertion,
    /// COM velocity change over the window (m/s, heading frame: +Z forward, +X left).
    pub delta_v: Vec3,
    /// Estimated push duration (s): the width of the acceleration peak at half its height
    /// (at least one frame; widened by the smoothing, so an upper estimate for short pushes).
    pub duration: f32,
    /// Estimated mean horizontal force (N, heading frame): m·Δv_xz / duration.
    pub force: Vec3,
}

/// The per-frame signals the detector works on.
struct Signals {
    poses: GlobalPoses,
    headings: Vec<Heading>,
    velocity: Vec<Vec3>,
    /// |a_xz| of the smoothed COM (m/s²).
    com_accel: Vec<f32>,
    /// The thresholded statistic (m/s²).
    accel: Vec<f32>,
}

fn signals(clip: &Clip, body: &BodyModel, cfg: &DetectorConfig) -> Signals {
    let dt = clip.frame_time;
    let poses = kinematics::forward_kinematics(clip);
    let headings = kinematics::headings(&clip.skeleton, &poses);
    let com = smooth(
        &momentum::whole_body(body, &poses, dt).com,
        dt,
        cfg.smoothing,
    );
    let velocity = derivative(&com, dt);
    let acc3 = derivative(&velocity, dt);
    let com_accel: Vec<f32> = acc3.iter().map(|a| horizontal(*a).length()).collect();
    let accel = match cfg.statistic {
        Statistic::ComAcceleration => com_accel.clone(),
        Statistic::Unexplained => unexplained_acceleration(clip, &poses, &com, &acc3),
    };
    Signals {
        poses,
        headings,
        velocity,
        com_accel,
        accel,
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
    let s = signals(clip, body, cfg);
    noise_of(&s.accel, clip.frame_time, cfg)
}

fn noise_of(accel: &[f32], dt: f32, cfg: &DetectorConfig) -> Option<NoiseLevel> {
    let (lo, hi) = interior(accel.len(), dt, cfg);
    if hi <= lo + 2 {
        return None;
    }
    let (median, sigma) = median_mad(&accel[lo..hi]);
    Some(NoiseLevel {
        median,
        sigma: sigma.max(1e-3),
    })
}

/// Every perturbation of a clip, with the default configuration.
pub fn detect(clip: &Clip, body: &BodyModel) -> Vec<Detection> {
    detect_with(clip, body, &DetectorConfig::default())
}

/// Every perturbation of a clip (metres), in time order.
pub fn detect_with(clip: &Clip, body: &BodyModel, cfg: &DetectorConfig) -> Vec<Detection> {
    let s = signals(clip, body, cfg);
    let Some(noise) = noise_of(&s.accel, clip.frame_time, cfg) else {
        return Vec::new();
    };
    let mut out: Vec<Detection> = Vec::new();
    for f in candidates(&s.accel, clip.frame_time, cfg, &noise) {
        let det = features_at(clip, body, cfg, &s, &noise, f);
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
    let s = signals(window, body, cfg);
    let noise = noise.or_else(|| noise_of(&s.accel, window.frame_time, cfg))?;
    candidates(&s.accel, window.frame_time, cfg, &noise)
        .into_iter()
        .map(|f| features_at(window, body, cfg, &s, &noise, f))
        .max_by(|a, b| a.score.total_cmp(&b.score))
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

fn features_at(
    clip: &Clip,
    body: &BodyModel,
    cfg: &DetectorConfig,
    s: &Signals,
    noise: &NoiseLevel,
    f: usize,
) -> Detection {
    let dt = clip.frame_time;
    let n = s.velocity.len();
    // Δv over the peak: where |a_xz| stays above half its height, widened by the smoothing on
    // each side, at most ±window.
    let (left, right) = half_height_extent(&s.com_accel, f);
    let pad = (cfg.smoothing / dt).round() as usize;
    let w = ((cfg.window / dt).round() as usize).max(1);
    let (a, b) = (
        f.saturating_sub((left + pad).min(w)),
        (f + (right + pad).min(w)).min(n - 1),
    );
    let heading = s.headings[f];
    let dv_world = s.velocity[b] - s.velocity[a];
    let delta_v = heading.to_local_dir(dv_world);
    let impulse = body.total_mass * horizontal(dv_world).length();
    let duration = (left + right + 1) as f32 * dt;
    // The steepest rise before the peak: for a push smoothed by the Gaussian, its start.
    let onset = (f - left..=f)
        .max_by(|&i, &j| {
            let rise = |k: usize| s.com_accel[k] - s.com_accel[k.saturating_sub(1)];
            rise(i).total_cmp(&rise(j)).then(j.cmp(&i))
        })
        .unwrap_or(f);
    Detection {
        frame: onset,
        time: onset as f32 * dt,
        peak_frame: f,
        score: (s.accel[f] - noise.median) / noise.sigma,
        accel: s.com_accel[f],
        statistic: s.accel[f],
        direction: Direction::of_force(delta_v),
        impulse,
        strength: Strength::of_impulse(impulse, body.total_mass),
        exertion: struck_segment(clip, &s.poses, a, b, dv_world),
        delta_v,
        duration,
        force: horizontal(delta_v) * (body.total_mass / duration),
    }
}

/// Frames before and after `f` where `x` stays above half of `x[f]`.
fn half_height_extent(x: &[f32], f: usize) -> (usize, usize) {
    let half = 0.5 * x[f];
    let left = (0..f).rev().take_while(|&i| x[i] > half).count();
    let right = (f + 1..x.len()).take_while(|&i| x[i] > half).count();
    (left, right)
}

/// Of the exertion joints, the one whose velocity change over frames `[a, b]` along the COM's
/// Δv is largest (waist when the skeleton names none of the others).
fn struck_segment(clip: &Clip, poses: &GlobalPoses, a: usize, b: usize, dv: Vec3) -> Exertion {
    let dir = horizontal(dv).normalize_or_zero();
    let dt = clip.frame_time;
    let vel = |f: usize, j: usize| {
        let (f0, f1) = (f.saturating_sub(1), (f + 1).min(poses.frames() - 1));
        (poses.position(f1, j) - poses.position(f0, j)) / ((f1 - f0).max(1) as f32 * dt)
    };
    Exertion::ALL
        .iter()
        .filter_map(|&e| {
            let j = e.joint(&clip.skeleton)?;
            Some((e, (vel(b, j) - vel(a, j)).dot(dir)))
        })
        .max_by(|x, y| x.1.total_cmp(&y.1))
        .map_or(Exertion::Waist, |(e, _)| e)
}
