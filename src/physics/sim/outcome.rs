//! The course of a physical reaction and its label: when the body is left to itself, when it
//! has recovered, how it rejoins the capture, which steps it took, whether it fell.
//!
//! Phases: *assisted* (before the push: the root spring and the feed-forward wrench hold the
//! body to the capture) → *free* at push onset (nothing external acts) → *rejoining* once
//! recovered (support and the capture's targets blend back over `rejoin_time`) → *rejoined*.
//! A fall ends the free phase for good: the body stays on its own.

use glam::Vec3;

use super::BalanceConfig;
use super::balance::Feedback;
use crate::labels::Outcome;

/// Where the reaction is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    Assisted,
    Free,
    Rejoining,
    Rejoined,
    Fallen,
}

/// A foot landing after the push.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Footstep {
    /// Seconds from the window start.
    pub time: f32,
    /// 0 = left, 1 = right.
    pub side: usize,
    /// Ankle position (m, world) at touchdown.
    pub position: Vec3,
    /// How far (m) the balance rule moved this foot's landing from the capture's.
    pub shift: f32,
    /// A recovery step: the landing moved by more than `BalanceConfig::step_shift`.
    pub recovery: bool,
}

/// One instant as the monitor sees it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Observation {
    pub t: f32,
    pub feedback: Feedback,
    /// Pelvis height over the ground (m), simulated and captured.
    pub pelvis_height: f32,
    pub ref_pelvis_height: f32,
    /// Trunk tilt from the vertical (rad), simulated and captured.
    pub tilt: f32,
    pub ref_tilt: f32,
    /// Ankle positions (m, world), left and right.
    pub feet: [Vec3; 2],
    /// Simulated minus captured pelvis position (m, horizontal).
    pub pelvis_offset: Vec3,
}

/// Follows a reaction from the push on.
#[derive(Clone, Debug)]
pub(crate) struct Monitor {
    cfg: BalanceConfig,
    pub phase: Phase,
    push_start: f32,
    push_end: f32,
    /// Horizontal offset (m) of the anchor from the captured root once recovered: the body
    /// rejoins the captured motion where the push left it, not where the capture is.
    pub offset: Vec3,
    pub steps: Vec<Footstep>,
    /// Largest trunk tilt beyond the capture's (rad) while free.
    pub max_tilt: f32,
    pub recovered_at: Option<f32>,
    pub fell_at: Option<f32>,
    contact: [bool; 2],
    air: [f32; 2],
    /// Contacts and air times before the last [`Monitor::contacts`] (a rising edge lands).
    before: ([bool; 2], [f32; 2]),
    swing_shift: [f32; 2],
}

/// Least time (s) in the air before a landing counts as a step.
const MIN_AIR: f32 = 0.08;

impl Monitor {
    pub fn new(cfg: BalanceConfig, push_start: f32, push_end: f32) -> Self {
        Monitor {
            cfg,
            phase: Phase::Assisted,
            push_start,
            push_end,
            offset: Vec3::ZERO,
            steps: Vec::new(),
            max_tilt: 0.0,
            recovered_at: None,
            fell_at: None,
            contact: [true; 2],
            air: [0.0; 2],
            before: ([true; 2], [0.0; 2]),
            swing_shift: [0.0; 2],
        }
    }

    /// Seconds from the window start when the push starts (and the body is let go).
    pub fn push_start(&self) -> f32 {
        self.push_start
    }

    /// Feet on the ground from their lowest points over it (m), with hysteresis.
    pub fn contacts(&mut self, lows: [f32; 2], dt: f32) -> [bool; 2] {
        self.before = (self.contact, self.air);
        for (side, low) in lows.into_iter().enumerate() {
            let c = &mut self.contact[side];
            *c = if *c {
                low < self.cfg.contact_off
            } else {
                low < self.cfg.contact_on
            };
            self.air[side] = if *c { 0.0 } else { self.air[side] + dt };
        }
        self.contact
    }

    /// The phase changes that only depend on time: free from the push's start on, rejoined
    /// `rejoin_time` after recovering. Called at the start of every step from `t`.
    pub fn advance(&mut self, t: f32) {
        if self.phase == Phase::Assisted && t + 1e-6 >= self.push_start {
            self.phase = Phase::Free;
        }
        if self.phase == Phase::Rejoining
            && t - self.recovered_at.unwrap_or(t) >= self.cfg.rejoin_time
        {
            self.phase = Phase::Rejoined;
        }
    }

    /// Advances the phases with what the body does at `obs.t` (after [`Monitor::contacts`]).
    pub fn update(&mut self, obs: &Observation) {
        let t = obs.t;
        let (contact_before, air_before) = self.before;
        if self.phase != Phase::Free {
            return;
        }
        let fb = &obs.feedback;
        for side in 0..2 {
            if !fb.contact[side] {
                let shift = (fb.error * self.cfg.placement_gain).length();
                self.swing_shift[side] = self.swing_shift[side].max(shift);
            } else if !contact_before[side] && air_before[side] >= MIN_AIR {
                let shift = self.swing_shift[side];
                self.steps.push(Footstep {
                    time: t,
                    side,
                    position: obs.feet[side],
                    shift,
                    recovery: shift > self.cfg.step_shift,
                });
                self.swing_shift[side] = 0.0;
            }
        }
        let tilt = (obs.tilt - obs.ref_tilt).max(0.0);
        self.max_tilt = self.max_tilt.max(tilt);
        if obs.pelvis_height < self.cfg.fall_height * obs.ref_pelvis_height
            || obs.tilt > self.cfg.fall_tilt
        {
            self.phase = Phase::Fallen;
            self.fell_at = Some(t);
        } else if self.recovered(obs) {
            self.phase = Phase::Rejoining;
            self.recovered_at = Some(t);
            self.offset = obs.pelvis_offset;
        }
    }

    /// Back within bounds by itself: COM velocity and capture point near the capture's, the
    /// trunk up, the pelvis high, a foot on the ground, and at least `min_free` after the push.
    fn recovered(&self, obs: &Observation) -> bool {
        let c = &self.cfg;
        let fb = &obs.feedback;
        obs.t >= self.push_end + c.min_free
            && fb.dv.length() < c.recover_dv
            && fb.error.length() < c.recover_cp
            && obs.tilt - obs.ref_tilt < c.recover_tilt
            && obs.pelvis_height > 0.85 * obs.ref_pelvis_height
            && (fb.contact[0] || fb.contact[1])
    }

    /// Scale (0–1) of the root spring and feed-forward wrench at `t`: full before the push,
    /// none while free or fallen, ramping back while rejoining.
    pub fn support(&self, t: f32) -> f32 {
        match self.phase {
            Phase::Assisted | Phase::Rejoined => 1.0,
            Phase::Free | Phase::Fallen => 0.0,
            Phase::Rejoining => self.ramp(t),
        }
    }

    /// Weight (0–1) of the balance rules over the capture's targets at `t`.
    pub fn feedback_weight(&self, t: f32) -> f32 {
        match self.phase {
            Phase::Assisted | Phase::Rejoined | Phase::Fallen => 0.0,
            Phase::Free => 1.0,
            Phase::Rejoining => 1.0 - self.ramp(t),
        }
    }

    fn ramp(&self, t: f32) -> f32 {
        let since = t - self.recovered_at.unwrap_or(t);
        (since / self.cfg.rejoin_time.max(1e-3)).clamp(0.0, 1.0)
    }

    /// Joint stiffness factor: the fallen body goes slack.
    pub fn joint_gain(&self) -> f32 {
        if self.phase == Phase::Fallen {
            self.cfg.fallen_joint_gain
        } else {
            1.0
        }
    }

    /// The recovery steps taken.
    pub fn recovery_steps(&self) -> usize {
        self.steps.iter().filter(|s| s.recovery).count()
    }

    /// The label: fall; stumble (more than `stumble_steps` recovery steps, a trunk tilt past
    /// `stumble_tilt`, or no recovery within the window); step; sway.
    pub fn outcome(&self) -> Outcome {
        if self.fell_at.is_some() {
            Outcome::Fall
        } else if self.recovered_at.is_none()
            || self.recovery_steps() > self.cfg.stumble_steps
            || self.max_tilt > self.cfg.stumble_tilt
        {
            Outcome::Stumble
        } else if self.recovery_steps() > 0 {
            Outcome::Step
        } else {
            Outcome::Sway
        }
    }
}
