//! Physically simulated pushes on real captures (Zordan & Hodgins 2002, "Motion capture-driven
//! simulations that hit and react"), on rapier3d.
//!
//! The body: one rapier rigid body per massive segment of [`BodyModel`] (capsule collider,
//! mass, COM and inertia from the segment table), spherical joints with implicit PD motors
//! that track the capture's local rotations (with the capture's joint rates as velocity
//! targets), and a root spring: a world-aligned, force-limited spring-damper from a kinematic
//! anchor on the captured root to the pelvis, plus an angular spring to the captured pelvis
//! orientation. A feed-forward force m (a_com − g) and torque dL/dt, read from the capture,
//! act on the pelvis so the whole body follows the captured COM without the spring having to
//! lag behind (the "hand of god" carries the weight; the ground plane with friction catches
//! feet that the push drives into it). A push is an impulse J = F·Δt spread over its duration
//! at the exertion joint's body; for a short reaction delay after it the joint motors' stiffness
//! and the horizontal and angular root gains drop (a person does not resist before reacting),
//! then ramp back, so the body is moved by the push and recovers toward the capture.
//!
//! Everything is pure: clips in, clips out, deterministic (rapier is deterministic for the
//! same inputs on one machine; nothing here is random).

mod balance;
mod control;
pub mod evaluate;
pub mod metrics;
pub mod outcome;
pub mod pendulum;
pub mod plan;
mod record;
mod reference;
mod rig;
mod run;
mod stance;
mod support;

use glam::{Quat, Vec3};

use crate::labels::{Direction, Exertion, Outcome, Strength};
use crate::mocap::Clip;
use crate::physics::body::BodyModel;

pub use balance::{capture_point, pendulum_omega, placement_rotation};
pub use outcome::{Footstep, Phase};
pub use pendulum::PendulumConfig;
pub use reference::GRAVITY;

/// A push to simulate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PushSpec {
    /// Frame of the base clip where the force starts.
    pub frame: usize,
    pub exertion: Exertion,
    /// Impulse magnitude |F|·Δt (N·s). 0 simulates the capture without a push.
    pub impulse: f32,
    /// Direction of the force in the heading frame at `frame` (+Z forward, +X left, Y up);
    /// normalised inside.
    pub direction: Vec3,
    /// Seconds the force lasts (constant force).
    pub duration: f32,
}

impl PushSpec {
    /// The direction bin of the force.
    pub fn direction_bin(&self) -> Direction {
        Direction::of_force(self.direction)
    }
    /// The strength level of the impulse for a body of `mass` kg.
    pub fn strength(&self, mass: f32) -> Strength {
        Strength::of_impulse(self.impulse, mass)
    }
}

/// Gains of the joint motors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointGains {
    /// Natural frequency (rad/s) of the joint PD: stiffness I ω², damping 2ζω I, with I the
    /// inertia of everything the joint carries about the joint (implicit, force-based motors).
    pub omega: f32,
    pub zeta: f32,
    /// Scale of the per-joint torque limits (1 = adult strength, see `rig::torque_limit`).
    pub torque_scale: f32,
}

impl JointGains {
    /// (stiffness, damping) per unit of carried inertia.
    pub fn joint_pd(&self) -> (f32, f32) {
        (self.omega * self.omega, 2.0 * self.zeta * self.omega)
    }
}

/// The root spring (SI units, force-based).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RootSpring {
    /// Horizontal stiffness (N/m) and damping (N·s/m).
    pub lin_stiffness: f32,
    pub lin_damping: f32,
    /// Vertical stiffness and damping.
    pub vert_stiffness: f32,
    pub vert_damping: f32,
    /// Angular stiffness (N·m/rad) and damping (N·m·s/rad).
    pub ang_stiffness: f32,
    pub ang_damping: f32,
    /// Force limit per axis (N) and torque limit per axis (N·m).
    pub max_force: f32,
    pub max_torque: f32,
}

/// Simulation settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimConfig {
    /// Physics rate (Hz); the actual step divides the clip's frame time evenly, at least this.
    pub rate_hz: f32,
    pub solver_iterations: usize,
    /// Seconds of history kept before the push in the window (less if the clip is shorter).
    pub history: f32,
    /// Seconds recorded after the push (the window needs all of it).
    pub after: f32,
    /// Seconds at the start of a base clip a window never includes (CMU clips jump by up to
    /// 0.4 rad per joint in their first frames after the T-pose).
    pub lead_in: f32,
    /// Ground friction coefficient.
    pub friction: f32,
    /// How far (m) a foot's sole reaches behind the ankle (the heel).
    pub heel: f32,
    pub gains: JointGains,
    pub root: RootSpring,
    /// Seconds after the push starts during which the root spring is weakened.
    pub reaction_delay: f32,
    /// Seconds over which it then ramps back to full strength.
    pub reaction_ramp: f32,
    /// Root spring (horizontal, angular) gain factor during the reaction delay.
    pub reaction_gain: f32,
    /// Joint motor stiffness factor during the reaction delay (Zordan & Hodgins lower the
    /// tracking gains at impact so the struck parts give way, then restore them). With
    /// `balance`, the legs keep their stiffness (they carry the body).
    pub joint_reaction_gain: f32,
    /// Physical reactions: from the push on, no root spring and no feed-forward wrench until
    /// the body has recovered by itself (see [`BalanceConfig`]). None: the root spring holds
    /// the body throughout, weakened for the reaction delay (the older, assisted reaction).
    pub balance: Option<BalanceConfig>,
    /// Physical reactions from the reduced balance model (see [`pendulum`]): the tracked
    /// body parts, with the whole body's path, the footsteps and any fall from an inverted
    /// pendulum over the support that nothing external holds after the push. None: the
    /// tracking simulation's result as it is.
    pub pendulum: Option<PendulumConfig>,
}

/// The balance controller and the outcome rules of a physical reaction (SI units, radians).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BalanceConfig {
    /// Fraction of the capture-point error (m) the swing foot's landing moves by.
    pub placement_gain: f32,
    /// Largest turn (rad) of the swing thigh away from the captured one.
    pub max_swing: f32,
    /// Ankle lean per metre of capture-point error (tan of the lean angle per m), and its
    /// limit (rad).
    pub ankle_gain: f32,
    pub max_ankle: f32,
    /// Natural frequency (rad/s) of a stance leg's joints, which carry the whole body.
    pub stance_omega: f32,
    /// Scale (0–1) of the virtual force the stance legs put on the COM once free: the
    /// capture's m (a_com − g), which the feed-forward wrench supplied while assisted (see
    /// `stance.rs`). 0 (the default, it has not yet been shown to help): the legs only
    /// track the capture.
    pub leg_force: f32,
    /// Blend (0–1) of a stance ankle's target from the captured ankle angle to the captured
    /// world orientation of the foot (1: the foot lies as the capture's does, the shin free).
    pub foot_world: f32,
    /// Damping (N·s/m per kg of body) of that force on the horizontal COM velocity error.
    pub com_damping: f32,
    /// A foot touches when its lowest point is under `contact_on` (m) over the ground and
    /// leaves when over `contact_off`.
    pub contact_on: f32,
    pub contact_off: f32,
    /// Least time (s) on its own after the push ends before the body may count as recovered.
    pub min_free: f32,
    /// Recovered: COM velocity (m/s) and capture-point error (m) relative to the capture
    /// under these, trunk tilt beyond the capture's under `recover_tilt` (rad).
    pub recover_dv: f32,
    pub recover_cp: f32,
    pub recover_tilt: f32,
    /// Seconds over which the root spring, the feed-forward wrench and the capture's targets
    /// come back once recovered.
    pub rejoin_time: f32,
    /// A fall: pelvis under this fraction of the captured pelvis height, or the trunk tilted
    /// past `fall_tilt` (rad) from the vertical.
    pub fall_height: f32,
    pub fall_tilt: f32,
    /// A stumble: trunk tilt beyond the capture's past this (rad), or more recovery steps
    /// than `stumble_steps`, or no recovery within the window.
    pub stumble_tilt: f32,
    pub stumble_steps: usize,
    /// A landing moved by more than this (m) is a recovery step.
    pub step_shift: f32,
    /// Joint stiffness factor once fallen.
    pub fallen_joint_gain: f32,
}

impl Default for BalanceConfig {
    fn default() -> Self {
        BalanceConfig {
            placement_gain: 1.0,
            max_swing: 0.6,
            ankle_gain: 1.5,
            max_ankle: 0.25,
            stance_omega: 20.0,
            leg_force: 0.0,
            foot_world: 0.0,
            com_damping: 0.0,
            contact_on: 0.025,
            contact_off: 0.045,
            min_free: 0.3,
            recover_dv: 0.3,
            recover_cp: 0.1,
            recover_tilt: 0.26,
            rejoin_time: 0.5,
            fall_height: 0.6,
            fall_tilt: 1.05,
            stumble_tilt: 0.52,
            stumble_steps: 2,
            step_shift: 0.05,
            fallen_joint_gain: 0.3,
        }
    }
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            rate_hz: 240.0,
            solver_iterations: 8,
            history: 1.0,
            after: 1.6,
            lead_in: 0.05,
            friction: 0.9,
            heel: 0.0,
            gains: JointGains {
                omega: 120.0,
                zeta: 1.0,
                torque_scale: 1.0,
            },
            root: RootSpring {
                lin_stiffness: 1500.0,
                lin_damping: 600.0,
                vert_stiffness: 20000.0,
                vert_damping: 1500.0,
                ang_stiffness: 800.0,
                ang_damping: 120.0,
                max_force: 1500.0,
                max_torque: 400.0,
            },
            reaction_delay: 0.15,
            reaction_ramp: 0.35,
            reaction_gain: 0.1,
            joint_reaction_gain: 0.1,
            balance: None,
            pendulum: None,
        }
    }
}

impl SimConfig {
    /// The default settings with physical reactions: from the push on nothing external holds
    /// the body, its path and footsteps come from the reduced balance model, and every window
    /// gets an outcome (sway, step, stumble or fall).
    pub fn physical() -> SimConfig {
        SimConfig {
            pendulum: Some(PendulumConfig::default()),
            ..SimConfig::default()
        }
    }

    /// The whole-body free simulation (work in progress, see docs/physical-reactions.md): the
    /// root spring and the feed-forward wrench switched off at the push, the balance rules of
    /// [`BalanceConfig`] acting on the rigid bodies. The released walk does not yet keep
    /// walking, so nearly every push ends in a fall.
    pub fn free_body() -> SimConfig {
        SimConfig {
            balance: Some(BalanceConfig::default()),
            ..SimConfig::default()
        }
    }
}

/// A simulated window.
#[derive(Clone, Debug)]
pub struct SimResult {
    /// The simulated frames (the window), same skeleton and rate as the base clip.
    pub clip: Clip,
    /// First frame of the window in the base clip.
    pub window_start: usize,
    /// Frame of the window where the push starts.
    pub push_frame_in_window: usize,
    /// Seconds the push lasts.
    pub push_duration: f32,
    /// The force (N) in the heading frame at the push frame, and in the world.
    pub force_heading: Vec3,
    pub force_world: Vec3,
    /// The joint the push acted on.
    pub joint: usize,
    /// Whole-body COM velocity (m/s) of the simulated body at every window frame, from the
    /// rigid bodies' own velocities (exact, not differenced).
    pub com_velocity: Vec<Vec3>,
    /// Whole-body COM (m) of the simulated body at every window frame.
    pub com: Vec<Vec3>,
    /// Height of the ground plane (m).
    pub ground_y: f32,
    /// Deepest any capsule went below the ground over the window (m, ≥ 0).
    pub max_sink: f32,
    /// Physics steps taken and the step (s).
    pub steps: usize,
    pub dt: f32,
    /// What the push did (None: the reaction was assisted, or there was no push).
    pub outcome: Option<Outcome>,
    /// Scale (0–1) of the root spring and the feed-forward wrench at every window frame, read
    /// back from the spring's motors: 0 = nothing external acts on the body.
    pub support: Vec<f32>,
    /// The widest any joint came apart (m) at every window frame: how well the joint solver
    /// keeps the body together under load.
    pub joint_gap: Vec<f32>,
    /// Feet landing after the push.
    pub footsteps: Vec<Footstep>,
    /// Window frames where the body had recovered by itself and where it fell.
    pub recovered_frame: Option<usize>,
    pub fell_frame: Option<usize>,
}

/// Why a push could not be simulated.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SimError {
    #[error("push frame {frame} is outside the clip ({frames} frames)")]
    PushOutOfRange { frame: usize, frames: usize },
    #[error("clip too short: {need} frames needed after the push, {have} available")]
    TooShort { need: usize, have: usize },
    #[error("the skeleton has no joint for exertion {0}")]
    NoExertionJoint(Exertion),
    #[error("push parameters must be finite, impulse ≥ 0 and duration > 0")]
    BadPush,
    #[error("the simulation diverged at window frame {frame}")]
    Diverged { frame: usize },
}

/// Simulates a push on a clip (metres, scaled) and records the window around it: up to
/// `cfg.history` seconds before the push and `cfg.after` seconds after it.
pub fn simulate_push(
    clip: &Clip,
    body: &BodyModel,
    push: &PushSpec,
    cfg: &SimConfig,
) -> Result<SimResult, SimError> {
    let frames = clip.frames();
    if push.frame >= frames {
        return Err(SimError::PushOutOfRange {
            frame: push.frame,
            frames,
        });
    }
    if !(push.impulse.is_finite()
        && push.impulse >= 0.0
        && push.duration.is_finite()
        && push.duration > 0.0
        && push.direction.is_finite())
    {
        return Err(SimError::BadPush);
    }
    let after = (cfg.after / clip.frame_time).ceil() as usize;
    if push.frame + after >= frames {
        return Err(SimError::TooShort {
            need: after,
            have: frames - 1 - push.frame,
        });
    }
    let joint = push
        .exertion
        .joint(&clip.skeleton)
        .ok_or(SimError::NoExertionJoint(push.exertion))?;
    let history = (cfg.history / clip.frame_time).round() as usize;
    let lead = (cfg.lead_in / clip.frame_time).ceil() as usize;
    let start = push.frame.saturating_sub(history).max(lead).min(push.frame);
    let end = push.frame + after + 1;
    let tracked = run::simulate_window(clip, body, (start, end), push, joint, cfg)?;
    Ok(match &cfg.pendulum {
        Some(p) if push.impulse > 0.0 => pendulum::react(clip, start, body, tracked, p),
        _ => tracked,
    })
}

/// Rotation helpers between glam 0.34 (ours) and rapier's glam (0.33, via glamx).
pub(crate) fn rv(v: Vec3) -> rapier3d::math::Vector {
    rapier3d::math::Vector::new(v.x, v.y, v.z)
}
pub(crate) fn gv(v: rapier3d::math::Vector) -> Vec3 {
    Vec3::new(v.x, v.y, v.z)
}
pub(crate) fn rq(q: Quat) -> rapier3d::math::Rotation {
    rapier3d::math::Rotation::from_xyzw(q.x, q.y, q.z, q.w)
}
pub(crate) fn gq(q: rapier3d::math::Rotation) -> Quat {
    Quat::from_xyzw(q.x, q.y, q.z, q.w)
}
