//! The online stage (the paper's sections V and VI): prediction, subset localization,
//! retrieval, blending. Pure and synchronous: no async, no I/O. The server calls
//! [`Engine::react`] off the reactor.

pub mod blend;
mod continuation;
pub mod eval;
pub mod features;
pub mod index;
pub mod library;
pub mod nominal;
pub mod predict;
pub mod response;
pub mod retrieve;
pub mod rig;
pub mod session;

use std::sync::Arc;
use std::time::Instant;

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

pub use blend::{BlendConfig, BlendMethod, Layering};
pub use index::{Index, IndexHandle};
pub use predict::{PredictConfig, PredictionModel};
pub use response::ResponseConfig;
pub use rig::Rig;
pub use session::{Playhead, Pose, Session};

use crate::labels::{Direction, Exertion, MAX_IMPULSE, MotionType, Strength, SubsetKey};
use crate::mocap::Clip;
use crate::mocap::kinematics::{self, Heading, HeadingRule};
use crate::physics::body::BodyModel;

/// What can go wrong answering a request.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EngineError {
    /// The request itself is wrong (maps to INVALID_ARGUMENT).
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// The request is fine but there is nothing to answer it with (unknown skeleton kind, empty
    /// database, no poses yet).
    #[error("no data: {0}")]
    NoData(String),
}

/// Engine parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EngineConfig {
    pub predict: PredictConfig,
    pub blend: BlendConfig,
    /// Where the push sends the body ([`response`]).
    pub response: ResponseConfig,
    /// σ of the Gaussian joint weights over hierarchy depth.
    pub weight_sigma: f32,
    /// Seconds of pose history a session keeps.
    pub history_seconds: f32,
    /// Number of runner-up candidates reported.
    pub runner_ups: usize,
    /// Motion type assumed when the history is too short to classify.
    pub default_motion: MotionType,
    /// 0 (the default): the motion type of streamed poses is the analysis classifier's on the
    /// history ([`crate::analysis::motion::classify_window`]); N > 0: the majority of the N
    /// database events nearest in pose features, which knows only the motions the database
    /// holds.
    pub motion_neighbours: usize,
    pub retrieval: RetrievalConfig,
}

/// How candidates are scored beyond the paper's eq. 8.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RetrievalConfig {
    /// Weight (per m²) of the pose term: candidates rank by eq. 8 − `pose_weight` · d², d the
    /// distance of the pose features ([`features`]) at the push (the term is reported as
    /// [`Retrieval::cost`], apart from the eq. 8 score). 0 ranks by eq. 8 alone, as the paper
    /// does.
    pub pose_weight: f32,
    /// Weight of the balance term: candidates rank by eq. 8 − `balance_weight` · b², b the
    /// distance of where the push leaves the body's balance ([`features::balance_features`]:
    /// the capture point after the push against each foot, and the push's own share, over the
    /// leg length), the query's push against each candidate's own. It sends a nudge to a
    /// swayed-off reaction and a shove to a recovery step or a fall. Reported in
    /// [`Retrieval::cost`]; 0 leaves it out.
    pub balance_weight: f32,
    /// When set, the subsets one strength level away (same motion, joint, direction) are
    /// searched too, their events costing this much (added to [`Retrieval::cost`]). `None` searches the subset alone.
    pub neighbour_cost: Option<f32>,
    /// Retrieve from every skeleton kind of the database, not only the session's: other kinds'
    /// momenta are compared role to role ([`index::Pooled`]) and a retrieved clip is
    /// retargeted onto the session's kind before blending.
    pub pool_kinds: bool,
    /// With `pool_kinds` off: a push whose motion type the session's kind holds no pushes of
    /// is retrieved from every kind's pushes of that type, as `pool_kinds` does, rather than
    /// from the kind's own pushes of another motion (a jumping character gets a jump's
    /// reaction captured on another skeleton, not a walk's).
    pub pool_missing_motion: bool,
}

impl RetrievalConfig {
    /// The paper's retrieval: eq. 8 over the located subset.
    pub const PAPER: RetrievalConfig = RetrievalConfig {
        pose_weight: 0.0,
        balance_weight: 0.0,
        neighbour_cost: None,
        pool_kinds: false,
        pool_missing_motion: false,
    };
}

impl Default for RetrievalConfig {
    fn default() -> Self {
        Self {
            pose_weight: 2.0,
            balance_weight: 40.0,
            neighbour_cost: Some(0.1),
            pool_kinds: false,
            pool_missing_motion: true,
        }
    }
}

impl Default for EngineConfig {
    fn default() -> Self {
        Self {
            predict: PredictConfig::default(),
            blend: BlendConfig::default(),
            response: ResponseConfig::default(),
            weight_sigma: 2.5,
            history_seconds: 2.0,
            runner_ups: 4,
            default_motion: MotionType::Walk,
            motion_neighbours: 0,
            retrieval: RetrievalConfig::default(),
        }
    }
}

/// In which frame a force is given.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ForceFrame {
    World,
    /// The character's heading frame (+Z forward, +X left, Y up).
    Heading,
}

/// A push: where, how hard (N), which way, for how long (s).
#[derive(Clone, Debug, PartialEq)]
pub struct Perturbation {
    pub joint: Exertion,
    pub force: Vec3,
    pub frame: ForceFrame,
    pub duration: f32,
    /// Where the client's character was going (its root, world frame) had it not been pushed,
    /// times after the push increasing; empty when the client does not say. Streamed poses only
    /// show the past, so without it the engine guesses the nominal future ([`nominal`]); with
    /// it the future's root follows this path ([`nominal::follow_path`]).
    pub intended_path: Vec<nominal::PathPoint>,
}

/// Microseconds spent per stage.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StageTimings {
    /// The character's motion around the push: the history and its nominal future (for
    /// streamed poses the cycle, library match or extrapolation of [`nominal`]).
    pub motion_us: u64,
    pub classify_us: u64,
    pub predict_us: u64,
    pub locate_us: u64,
    pub retrieve_us: u64,
    pub blend_us: u64,
}

/// What was retrieved and from where.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Retrieval {
    pub clip_id: i64,
    pub clip_name: String,
    pub event_id: i64,
    /// Frame of the retrieved clip where its push lands.
    pub event_frame: usize,
    /// The subset located (with `retrieval.neighbour_cost` set, its neighbours one strength
    /// level away were searched too).
    pub subset: SubsetKey,
    /// The subset asked for, when it was empty and `subset` is its nearest neighbour.
    pub fallback_from: Option<SubsetKey>,
    /// The similarity S of eq. 8 between the predicted and the retrieved momenta, in [−1, 1].
    pub score: f32,
    /// The extra costs [`RetrievalConfig`] adds (pose term, balance term, neighbour-subset
    /// cost), ≥ 0; candidates rank by `score − cost`.
    pub cost: f32,
    /// Candidates searched.
    pub candidates: usize,
    /// The next best candidates, best first.
    pub runner_ups: Vec<RunnerUp>,
    /// The reaction was layered onto the character's own motion ([`blend::layer`]) rather than
    /// blended onto the retrieved clip.
    pub layered: bool,
}

/// A candidate that came close: database event id, eq. 8 similarity S in [−1, 1] and extra
/// cost (as in [`Retrieval`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct RunnerUp {
    pub event_id: i64,
    pub score: f32,
    pub cost: f32,
}

/// The answer to a push.
#[derive(Clone, Debug)]
pub struct Reaction {
    /// K predicted frames from the push (frame 0 = the pose at the push).
    pub predicted: Vec<Pose>,
    /// The blended continuation from the push on.
    pub continuation: Vec<Pose>,
    /// Seconds between frames of both.
    pub frame_time: f32,
    pub retrieval: Retrieval,
    pub motion: MotionType,
    /// ΔL of eq. 5 (world, kg·m²/s).
    pub delta_l: Vec3,
    pub timings: StageTimings,
}

/// The synthesis engine: an index snapshot source and parameters. Cheap to share (`Arc`).
#[derive(Debug)]
pub struct Engine {
    pub index: Arc<IndexHandle>,
    pub config: EngineConfig,
}

pub mod react;

impl Engine {
    pub fn new(index: Arc<IndexHandle>, config: EngineConfig) -> Self {
        Self { index, config }
    }

    /// The body height (m) at which a kind's session skeleton has legs `leg` m long (its
    /// reference subject's height scaled by the leg ratio); `None` for an unknown kind.
    pub fn height_for_leg(&self, topology: &str, leg: f32) -> Option<f32> {
        let index = self.index.load();
        let rec = index.clips.iter().find(|c| c.topology == topology)?;
        let own = blend::leg_length(&rec.clip.skeleton).max(1e-3);
        Some(rec.height.max(0.5) * leg / own)
    }

    /// Opens a session for a skeleton kind and a body (kg, m).
    pub fn session(&self, topology: &str, mass: f32, height: f32) -> Result<Session, EngineError> {
        if !(mass.is_finite() && (20.0..=300.0).contains(&mass)) {
            return Err(EngineError::InvalidInput(format!(
                "body mass {mass} kg is outside 20–300 kg"
            )));
        }
        if !(height.is_finite() && (0.5..=2.8).contains(&height)) {
            return Err(EngineError::InvalidInput(format!(
                "body height {height} m is outside 0.5–2.8 m"
            )));
        }
        let index = self.index.load();
        let Some(rec) = index.clips.iter().find(|c| c.topology == topology) else {
            return Err(EngineError::NoData(format!(
                "unknown skeleton kind {topology:?}"
            )));
        };
        let mut skel = (*rec.clip.skeleton).clone();
        skel.scale(height / rec.height.max(0.5));
        let body = BodyModel::new(&skel, mass, height);
        Ok(Session {
            topology: topology.to_string(),
            rig: Arc::new(Rig::of(&skel)),
            skeleton: Arc::new(skel),
            body,
            history: Default::default(),
            playhead: None,
            history_seconds: self.config.history_seconds as f64,
            frame_time: rec.clip.frame_time,
            spare: Vec::new(),
        })
    }

    /// Answers a push with the default strategy (the paper's, with our prediction model).
    pub fn react(&self, session: &Session, push: &Perturbation) -> Result<Reaction, EngineError> {
        react::react(self, session, push, &react::Options::default())
    }
}

/// Checks a perturbation's values.
pub fn validate_perturbation(p: &Perturbation, mass: f32) -> Result<(), EngineError> {
    let bad = |m: String| Err(EngineError::InvalidInput(m));
    if !p.force.is_finite() {
        return bad("force is not finite".into());
    }
    if !(p.duration.is_finite() && p.duration > 0.0 && p.duration <= 1.0) {
        return bad(format!("duration {} s must be in (0, 1]", p.duration));
    }
    let impulse = p.force.length() * p.duration;
    if impulse <= 0.0 {
        return bad("force is zero".into());
    }
    nominal::check_path(&p.intended_path).map_err(EngineError::InvalidInput)?;
    let limit = MAX_IMPULSE * mass / 70.0;
    if impulse > limit {
        return bad(format!(
            "impulse {impulse:.0} N·s exceeds the {limit:.0} N·s a body of {mass} kg can be pushed with"
        ));
    }
    Ok(())
}

/// The subset key of a push on a body of `mass` kg, force given in the heading frame.
pub fn subset_key(
    motion: MotionType,
    joint: Exertion,
    force_heading: Vec3,
    duration: f32,
    mass: f32,
) -> SubsetKey {
    SubsetKey {
        motion,
        exertion: joint,
        strength: Strength::of_impulse(force_heading.length() * duration, mass),
        direction: Direction::of_force(force_heading),
    }
}

/// The heading of a clip's frame.
pub fn heading_at(clip: &Clip, f: usize) -> Heading {
    heading_with(&HeadingRule::for_skeleton(&clip.skeleton), clip, f)
}

/// [`heading_at`] with the skeleton's heading rule already solved ([`Rig::heading`]).
pub fn heading_with(rule: &HeadingRule, clip: &Clip, f: usize) -> Heading {
    kinematics::frame_heading(rule, clip, f)
}

/// Frames of a clip as timed poses starting at `t0`.
pub fn to_poses(clip: &Clip, t0: f64) -> Vec<Pose> {
    (0..clip.frames())
        .map(|f| Pose {
            time: t0 + f as f64 * clip.frame_time as f64,
            root: clip.root_translation[f],
            rotations: clip.frame_rotations(f).to_vec(),
        })
        .collect()
}

fn micros(t: Instant) -> u64 {
    t.elapsed().as_micros() as u64
}

/// Identity-rotation check used by tests and validation.
pub fn is_unit(q: Quat) -> bool {
    (q.length() - 1.0).abs() <= 1e-2
}
