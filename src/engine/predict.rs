//! Prediction (the paper's eq. 5–7): the change of angular momentum a push causes, and the K
//! frames that follow it.
//!
//! The nominal motion is what the character would have done without the push: the rest of a
//! database clip when the client plays one, else the last locomotion cycle of the history
//! repeated ([`super::nominal`]), else an extrapolation of the newest pose (every joint keeps
//! turning at its current local angular velocity, decaying with
//! [`PredictConfig::nominal_decay`]; the root keeps its horizontal velocity).
//!
//! On top of it the push adds, decaying with [`PredictConfig::decay`] as balance recovers:
//! - [`PredictionModel::Paper`]: ΔL = r × F·Δt at the struck joint only (eq. 7), turned into an
//!   extra angular velocity of that joint's segment, Δω = ΔL / I (I about the joint, along ΔL).
//! - [`PredictionModel::Chain`] (default): the same ΔL about the struck joint's pivot (its
//!   parent) turns the whole subtree hanging from the pivot, plus the whole body turns about its
//!   COM by (c→point) × J / I_body and the root takes the linear impulse Δv = J / m.
//!
//! In both, the root takes the linear impulse F·Δt / m, decaying with
//! [`PredictConfig::root_decay`]. Predicted momenta come from the predicted frames through the
//! same pipeline as the database's ([`crate::physics::momentum::clip_momenta`]).

use glam::{Quat, Vec3};

use crate::mocap::Clip;
use crate::mocap::kinematics::{self, HeadingRule};
use crate::physics::body::BodyModel;
use crate::physics::momentum::{self, SAMPLE_INTERVAL, SAMPLES_PER_MATCH, Samples};

/// Which prediction model to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PredictionModel {
    Paper,
    Chain,
}

/// Prediction parameters.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct PredictConfig {
    pub model: PredictionModel,
    /// Seconds predicted after the push (≥ the 1.5 s the similarity compares).
    pub horizon: f32,
    /// Time constant (s) of the decay of the push's extra angular velocity.
    pub decay: f32,
    /// Time constant (s) of the decay of the root's extra linear velocity.
    pub root_decay: f32,
    /// Time constant (s) of the decay of the extrapolated joint velocities.
    pub nominal_decay: f32,
    /// The nominal future of streamed poses repeats the last locomotion cycle when the history
    /// has one ([`super::nominal`]); false (or no cycle) extrapolates constant velocities.
    pub periodic_nominal: bool,
    /// The nominal future of streamed poses is what the database's nearest unperturbed capture
    /// did next ([`super::library`]), when the skeleton kind has one; before the last cycle
    /// repeated and constant velocities.
    pub library_nominal: bool,
    /// Captures the library's match is chosen among ([`super::library::consensus`]): the
    /// nearest rows of this many different captures, the one whose next second agrees best with
    /// the others' taken. 1 takes the nearest row. Not with a client's intended path, which
    /// already says where the character goes.
    pub library_consensus: usize,
    /// Weight of that agreement (m², summed over the feature joints at
    /// [`super::library::CONSENSUS_S`]) against the match's own distance.
    pub library_consensus_weight: f32,
}

impl Default for PredictConfig {
    fn default() -> Self {
        Self {
            model: PredictionModel::Chain,
            horizon: 1.6,
            decay: 0.35,
            root_decay: 0.5,
            nominal_decay: 0.3,
            periodic_nominal: true,
            library_nominal: true,
            library_consensus: 3,
            library_consensus_weight: 0.3,
        }
    }
}

/// A push on a joint: force in newtons (world frame) for `duration` seconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Push {
    pub joint: usize,
    pub force: Vec3,
    pub duration: f32,
}

/// What [`predict`] returns.
#[derive(Clone, Debug)]
pub struct Prediction {
    /// K frames from the push (frame 0 is the pose at the push).
    pub frames: Clip,
    /// Heading-frame joint momenta, [`SAMPLES_PER_MATCH`] samples every 1/6 s from the push.
    pub momenta: Samples,
    /// ΔL (world, kg·m²/s) of eq. 5.
    pub delta_l: Vec3,
}

/// Extends `history` (whose last frame is "now") by `frames` extrapolated frames.
pub fn extrapolate(history: &Clip, frames: usize, decay: f32) -> Clip {
    let (n, j) = (history.frames(), history.joints());
    // The history, in buffers made for the frames to come (a clone would be copied again
    // when they grow).
    let mut out = Clip {
        skeleton: history.skeleton.clone(),
        frame_time: history.frame_time,
        root_translation: Vec::with_capacity(n + frames),
        rotations: Vec::with_capacity((n + frames) * j),
        translations: history.translations.clone(),
    };
    out.root_translation
        .extend_from_slice(&history.root_translation);
    out.rotations.extend_from_slice(&history.rotations);
    extrapolate_onto(out, frames, decay)
}

/// [`extrapolate`] in place on an owned `history` (its buffers grow only if they have no
/// room).
pub fn extrapolate_onto(history: Clip, frames: usize, decay: f32) -> Clip {
    let mut out = history;
    let (n, j) = (out.frames(), out.joints());
    out.root_translation.reserve(frames);
    out.rotations.reserve(frames * j);
    let dt = out.frame_time;
    let last = out.frame_rotations(n - 1).to_vec();
    let prev = if n >= 2 {
        out.frame_rotations(n - 2).to_vec()
    } else {
        last.clone()
    };
    let omega: Vec<Vec3> = last
        .iter()
        .zip(&prev)
        .map(|(b, a)| kinematics::angular_velocity(*a, *b, dt))
        .collect();
    let r1 = out.root_translation[n - 1];
    let r0 = if n >= 2 {
        out.root_translation[n - 2]
    } else {
        r1
    };
    let mut v = (r1 - r0) / dt;
    v.y = 0.0;
    for k in 1..=frames {
        let t = k as f32 * dt;
        let s = decay * (1.0 - (-t / decay).exp());
        out.root_translation.push(r1 + v * t);
        for i in 0..j {
            // ω is the world-frame velocity of the local rotation: rotate on the left.
            out.rotations
                .push((Quat::from_scaled_axis(omega[i] * s) * last[i]).normalize());
        }
    }
    out
}

/// Predicts the motion after a push landing at frame `p` of `motion` (history up to `p`, the
/// nominal future after it; at least one frame). Returns K frames from `p`.
pub fn predict(
    motion: &Clip,
    p: usize,
    body: &BodyModel,
    push: &Push,
    cfg: &PredictConfig,
) -> Prediction {
    let rule = HeadingRule::for_skeleton(&motion.skeleton);
    predict_with(&rule, motion, p, body, push, cfg)
}

/// [`predict`] with the heading rule of `motion`'s skeleton already solved.
pub fn predict_with(
    rule: &HeadingRule,
    motion: &Clip,
    p: usize,
    body: &BodyModel,
    push: &Push,
    cfg: &PredictConfig,
) -> Prediction {
    let dt = motion.frame_time;
    let k = ((cfg.horizon / dt).ceil() as usize + 1).min(motion.frames() - p);
    let (pos0, rot0) = kinematics::frame_pose(motion, p);
    let impulse = push.force * push.duration;
    let (plan, delta_l) = plan_push(
        &pos0,
        &rot0,
        &motion.skeleton.parents,
        body,
        push,
        impulse,
        cfg.model,
    );
    // Frames from one before the push (for the angular velocity at the push) to p + k.
    let start = p.saturating_sub(1);
    let mut out = motion.slice(start, p + k);
    let skel = motion.skeleton.clone();
    let n = skel.len();
    let turns_joint = plan.joint_dw != Vec3::ZERO;
    // Every joint turns by the body's rotation B, the subtree's also by the joint's J first.
    // A joint turned with its parent keeps its local rotation ((T·g_p)⁻¹·T·g = g_p⁻¹·g), so only
    // the root's and the subtree's top joint's change: the top's parent turns by B alone.
    let top = turns_joint
        .then(|| {
            (0..n).find(|&j| plan.subtree[j] && skel.parents[j].is_some_and(|q| !plan.subtree[q]))
        })
        .flatten();
    // The top's parent and its ancestors, root first.
    let mut chain = Vec::new();
    let mut a = top.and_then(|v| skel.parents[v]);
    while let Some(j) = a {
        chain.push(j);
        a = skel.parents[j];
    }
    chain.reverse();
    for f in (p - start)..out.frames() {
        let t = (f - (p - start)) as f32 * dt;
        let ang = cfg.decay * (1.0 - (-t / cfg.decay).exp());
        let lin = cfg.root_decay * (1.0 - (-t / cfg.root_decay).exp());
        out.root_translation[f] += plan.root_dv * lin;
        let frame = &mut out.rotations[f * n..(f + 1) * n];
        let body_turn = Quat::from_scaled_axis(plan.body_dw * ang);
        let joint_turn = Quat::from_scaled_axis(plan.joint_dw * ang);
        if let Some(v) = top {
            let parent = chain.iter().fold(Quat::IDENTITY, |g, &j| g * frame[j]);
            let own = parent * frame[v];
            frame[v] =
                ((body_turn * parent).conjugate() * (joint_turn * (body_turn * own))).normalize();
        }
        let root = body_turn * frame[0];
        frame[0] = if turns_joint && plan.subtree[0] {
            joint_turn * root
        } else {
            root
        };
    }
    let t0 = (p - start) as f32 * dt;
    let momenta =
        momentum::sampled_momenta_with(body, &out, rule, t0, SAMPLE_INTERVAL, SAMPLES_PER_MATCH);
    // The frames from the push on: the one before it dropped in place.
    let drop = p - start;
    out.root_translation.drain(..drop);
    out.rotations.drain(..drop * n);
    if let Some(t) = out.translations.as_mut() {
        t.drain(..drop * n);
    }
    let frames = out;
    Prediction {
        frames,
        momenta,
        delta_l,
    }
}

/// The velocity changes a push causes, computed at the push frame.
struct Plan {
    root_dv: Vec3,
    /// Whole-body angular velocity change (world), about the COM.
    body_dw: Vec3,
    /// Angular velocity change of the rotated joint's subtree (world).
    joint_dw: Vec3,
    /// Which joints the joint-level rotation moves.
    subtree: Vec<bool>,
}

fn plan_push(
    pos: &[Vec3],
    rot: &[Quat],
    parents: &[Option<usize>],
    body: &BodyModel,
    push: &Push,
    impulse: Vec3,
    model: PredictionModel,
) -> (Plan, Vec3) {
    let n = pos.len();
    let com = body.com(pos, rot);
    let point = pos[push.joint];
    let root_dv = impulse / body.total_mass.max(1.0);
    let (pivot_joint, pivot) = match (model, parents[push.joint]) {
        (PredictionModel::Paper, _) => (push.joint, point),
        (PredictionModel::Chain, Some(pj)) => (pj, pos[pj]),
        (PredictionModel::Chain, None) => (0, com),
    };
    // eq. 5. In the paper's model the lever arm runs from the struck joint's parent.
    let lever_from = match (model, parents[push.joint]) {
        (_, Some(pj)) => pos[pj],
        (_, None) => com,
    };
    let delta_l = momentum::impulse_delta_l(lever_from, point, push.force, push.duration);
    let mut subtree = vec![false; n];
    subtree[pivot_joint] = true;
    for j in 0..n {
        if let Some(pj) = parents[j]
            && subtree[pj]
        {
            subtree[j] = true;
        }
    }
    if model == PredictionModel::Paper {
        // Only the struck segment turns.
        subtree.iter_mut().enumerate().for_each(|(j, s)| {
            *s = j == push.joint || crate::mocap::skeleton::is_below(parents, j, push.joint)
        });
    }
    let members: Vec<usize> = (0..n).filter(|&j| subtree[j]).collect();
    let joint_dw = angular_change(body, pos, rot, &members, pivot, delta_l);
    let body_dw = if model == PredictionModel::Chain {
        let all: Vec<usize> = (0..n).collect();
        angular_change(body, pos, rot, &all, com, (point - com).cross(impulse))
    } else {
        Vec3::ZERO
    };
    (
        Plan {
            root_dv,
            body_dw,
            joint_dw,
            subtree,
        },
        delta_l,
    )
}

/// Δω = ΔL / I for a set of segments turning rigidly about `pivot`, with I their inertia about
/// the axis of ΔL through the pivot.
fn angular_change(
    body: &BodyModel,
    pos: &[Vec3],
    rot: &[Quat],
    members: &[usize],
    pivot: Vec3,
    delta_l: Vec3,
) -> Vec3 {
    let mag = delta_l.length();
    if mag < 1e-9 {
        return Vec3::ZERO;
    }
    let axis = delta_l / mag;
    let mut inertia = 0.0;
    for &j in members {
        let s = &body.segments[j];
        if s.mass <= 0.0 {
            continue;
        }
        let c = s.com_world(pos[j], rot[j]);
        let d = (c - pivot).reject_from_normalized(axis);
        let own = momentum::world_inertia(s.inertia_local(s.com), rot[j]);
        inertia += s.mass * d.length_squared() + axis.dot(own * axis);
    }
    // A floor so a push on a nearly massless chain does not spin it absurdly.
    axis * (mag / inertia.max(0.05))
}
