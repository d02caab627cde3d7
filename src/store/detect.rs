//! What ingest asks when the manifest does not say: a clip's motion type and its pushes.
//!
//! [`Detector`] is the seam (tests can plug their own); [`Analysis`], the default, is the
//! project's analysis module: motion type from the arm rotation range and root trajectory
//! ([`crate::analysis::classify`], the paper's section VI.B), pushes from the second derivative
//! of the centre of mass ([`crate::analysis::detect`], section IV). Everything a detector
//! decides is stored as *detected*, never as labelled.

use glam::Vec3;

use crate::analysis;
use crate::labels::{Direction, Exertion, MotionType, Strength};
use crate::mocap::Clip;
use crate::physics::body::BodyModel;

/// Push duration (s) given to detected events: the detector measures an impulse, not how long
/// the force lasted, so the force is stored as impulse / this (the simulation's nominal push).
pub const DETECTED_PUSH_DURATION: f32 = 0.1;

/// A push found in an unlabelled clip.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectedPush {
    /// Frame of the clip (after skipped frames) where the push lands.
    pub frame: usize,
    pub exertion: Exertion,
    pub strength: Strength,
    pub direction: Direction,
    /// Estimated force (N, heading frame), its duration (s) and impulse (N·s).
    pub force: Vec3,
    pub duration: f32,
    pub impulse: f32,
    /// Detector confidence (larger is surer), stored with the event.
    pub score: f32,
}

/// Fills in what a manifest leaves out. Pure: called on rayon threads.
pub trait Detector: Send + Sync {
    /// The clip's motion type (clip in metres, seconds).
    fn motion_type(&self, clip: &Clip) -> MotionType;
    /// Pushes in a clip the manifest labels none for.
    fn perturbations(&self, clip: &Clip, body: &BodyModel) -> Vec<DetectedPush>;
}

/// The analysis module's classifier and detector, default configuration.
#[derive(Clone, Copy, Debug, Default)]
pub struct Analysis;

impl Detector for Analysis {
    fn motion_type(&self, clip: &Clip) -> MotionType {
        analysis::classify(clip)
    }

    fn perturbations(&self, clip: &Clip, body: &BodyModel) -> Vec<DetectedPush> {
        analysis::detect(clip, body)
            .into_iter()
            .map(|d| {
                let along = Vec3::new(d.delta_v.x, 0.0, d.delta_v.z).normalize_or_zero();
                let along = if along == Vec3::ZERO {
                    d.direction.unit_force()
                } else {
                    along
                };
                DetectedPush {
                    frame: d.frame,
                    exertion: d.exertion,
                    strength: d.strength,
                    direction: d.direction,
                    force: along * d.impulse / DETECTED_PUSH_DURATION,
                    duration: DETECTED_PUSH_DURATION,
                    impulse: d.impulse,
                    score: d.score,
                }
            })
            .collect()
    }
}

/// Detects nothing and calls every clip a walk: for tests and tools that want labels only.
#[derive(Clone, Copy, Debug, Default)]
pub struct LabelsOnly;

impl Detector for LabelsOnly {
    fn motion_type(&self, _: &Clip) -> MotionType {
        MotionType::Walk
    }
    fn perturbations(&self, _: &Clip, _: &BodyModel) -> Vec<DetectedPush> {
        Vec::new()
    }
}
