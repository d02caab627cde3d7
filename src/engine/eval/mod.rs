//! Leave-one-out evaluation over the labelled perturbation events (`recoil eval`).
//!
//! For every labelled event: the query is the pose history before the push plus the labelled
//! force; the ground truth is what the capture (or simulation) did after it. Candidates from
//! the same group (the query itself and every clip made from the same base clip and push time)
//! are excluded. Each method's continuation is compared with the ground truth over
//! [`EvalOptions::window`] seconds after the push.

pub mod metrics;
mod report;

pub use report::{mean_mpjpe, rows, to_markdown};

use std::time::Instant;

use glam::Vec3;
use rayon::prelude::*;
use serde::Serialize;

use super::react::{self, Options, Pick, Search};
use super::{
    BlendMethod, Engine, ForceFrame, Perturbation, Pose, PredictionModel, Session, StageTimings,
    to_poses,
};
use crate::mocap::Clip;
use crate::physics::body::BodyModel;

/// The methods compared.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Method {
    /// Keep playing the unperturbed motion (the base capture when found, else the extrapolated
    /// nominal motion).
    NoReaction,
    /// A random clip of the located subset.
    RandomInSubset,
    /// Motion-matching-style pose features at the push frame, nearest neighbour over the whole
    /// database.
    PoseNearest,
    /// Eq. 8 over the whole database, no subsets.
    WholeDatabase,
    /// The paper: subset + eq. 8 with ΔL at the struck joint only.
    Paper,
    /// Ours: subset + eq. 8 with the chain prediction model (momentum through the pivot's
    /// subtree, whole-body turn and root impulse).
    Chain,
    /// Ours with a cross-fade instead of inertialization (to compare the transitions).
    ChainCrossfade,
}

impl Method {
    pub const ALL: [Method; 7] = [
        Method::NoReaction,
        Method::RandomInSubset,
        Method::PoseNearest,
        Method::WholeDatabase,
        Method::Paper,
        Method::Chain,
        Method::ChainCrossfade,
    ];
    pub fn name(self) -> &'static str {
        match self {
            Method::NoReaction => "no reaction",
            Method::RandomInSubset => "random in subset",
            Method::PoseNearest => "pose nearest neighbour",
            Method::WholeDatabase => "whole database (eq. 8, no subsets)",
            Method::Paper => "paper (subset + eq. 8, ΔL at struck joint)",
            Method::Chain => "ours (subset + eq. 8, chain prediction)",
            Method::ChainCrossfade => "ours, cross-fade blend",
        }
    }
}

/// Evaluation parameters.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    /// Seconds compared after the push.
    pub window: f32,
    /// Seconds of history given to the query.
    pub history: f32,
    /// At most this many queries (evenly spread over the labelled events); 0 = all.
    pub max_queries: usize,
    pub seed: u64,
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            window: 1.5,
            history: 1.0,
            max_queries: 0,
            seed: 1,
        }
    }
}

/// One method's result on one query.
#[derive(Clone, Debug, Serialize)]
pub struct Outcome {
    pub method: Method,
    pub mpjpe_cm: f32,
    pub root_cm: f32,
    /// Retrieved event has the query's exertion, strength, direction, motion type.
    pub same_labels: [bool; 4],
    pub smooth_ratio: f32,
    pub skate_cm: f32,
    pub timings: StageTimings,
    pub total_us: u64,
}

/// Everything `recoil eval` reports.
#[derive(Clone, Debug, Serialize)]
pub struct EvalReport {
    pub queries: usize,
    pub skipped: usize,
    pub events: usize,
    pub clips: usize,
    pub outcomes: Vec<Outcome>,
    pub window: f32,
}

/// Runs the evaluation on the engine's current index.
pub fn evaluate(engine: &Engine, opts: &EvalOptions) -> EvalReport {
    let index = engine.index.load();
    let labelled: Vec<usize> = (0..index.events.len())
        .filter(|&e| index.events[e].labelled)
        .collect();
    let picked: Vec<usize> = if opts.max_queries > 0 && labelled.len() > opts.max_queries {
        (0..opts.max_queries)
            .map(|i| labelled[i * labelled.len() / opts.max_queries])
            .collect()
    } else {
        labelled
    };
    let pose_db = PoseFeatures::build(&index);
    let results: Vec<Option<Vec<Outcome>>> = picked
        .par_iter()
        .map(|&q| evaluate_query(engine, &index, &pose_db, q, opts))
        .collect();
    let skipped = results.iter().filter(|r| r.is_none()).count();
    let outcomes: Vec<Outcome> = results.into_iter().flatten().flatten().collect();
    EvalReport {
        queries: picked.len() - skipped,
        skipped,
        events: index.events.len(),
        clips: index.clips.len(),
        outcomes,
        window: opts.window,
    }
}

fn evaluate_query(
    engine: &Engine,
    index: &super::Index,
    pose_db: &PoseFeatures,
    q: usize,
    opts: &EvalOptions,
) -> Option<Vec<Outcome>> {
    let ev = &index.events[q];
    let rec = &index.clips[ev.clip];
    let clip = &rec.clip;
    let dt = clip.frame_time;
    let f = ev.frame;
    let n = (opts.window / dt).round() as usize + 1;
    let hist = (opts.history / dt) as usize;
    if f < hist.max(2) || f + n > clip.frames() || ev.force_heading.length() < 1e-6 {
        return None;
    }
    let truth = clip.slice(f, f + n);
    let mut session = Session {
        topology: rec.topology.clone(),
        skeleton: clip.skeleton.clone(),
        body: BodyModel::new(&clip.skeleton, rec.mass, rec.height),
        history: Default::default(),
        playhead: None,
        history_seconds: opts.history as f64 + 0.1,
        frame_time: dt,
    };
    for k in f - hist..=f {
        session
            .push_pose(Pose {
                time: k as f64 * dt as f64,
                root: clip.root_translation[k],
                rotations: clip.frame_rotations(k).to_vec(),
            })
            .ok()?;
    }
    let push = Perturbation {
        joint: ev.key.exertion,
        force: ev.force_heading,
        frame: ForceFrame::Heading,
        duration: ev.impulse / ev.force_heading.length(),
    };
    let exclude = |e: usize| index.events[e].group == ev.group;
    let joints: Vec<usize> = session.body.massive_joints().collect();
    let feet = metrics::feet(clip);
    let ground = metrics::ground_level(clip, &feet);
    let p99 = metrics::accel_p99(clip, &joints).max(1e-3);
    let before = clip.frame_rotations(f - 1).to_vec();
    let mut out = Vec::new();
    for method in Method::ALL {
        let t = Instant::now();
        let ctx = Ctx {
            engine,
            index,
            pose_db,
            session: &session,
            push: &push,
            exclude: &exclude,
        };
        let (cont, event, timings) = run_method(&ctx, method, opts.seed ^ q as u64)?;
        let total_us = t.elapsed().as_micros() as u64;
        let cont = cont.slice(0, n);
        let same_labels = match event {
            Some(e) => {
                let k = index.events[e].key;
                [
                    k.exertion == ev.key.exertion,
                    k.strength == ev.key.strength,
                    k.direction == ev.key.direction,
                    k.motion == ev.key.motion,
                ]
            }
            None => [false; 4],
        };
        out.push(Outcome {
            method,
            mpjpe_cm: metrics::mpjpe_cm(&cont, &truth, &joints),
            root_cm: metrics::root_error_cm(&cont, &truth),
            same_labels,
            smooth_ratio: metrics::peak_accel(
                &before,
                &cont,
                &joints,
                engine.config.blend.crossfade.max(0.3),
            ) / p99,
            skate_cm: metrics::foot_skate_cm(&cont, &feet, ground, 0.05),
            timings,
            total_us,
        });
    }
    Some(out)
}

/// What every method of one query shares.
struct Ctx<'a> {
    engine: &'a Engine,
    index: &'a super::Index,
    pose_db: &'a PoseFeatures,
    session: &'a Session,
    push: &'a Perturbation,
    exclude: &'a (dyn Fn(usize) -> bool + Sync),
}

/// Runs one method; returns its continuation, the retrieved event (if any) and the timings.
fn run_method(ctx: &Ctx, method: Method, seed: u64) -> Option<(Clip, Option<usize>, StageTimings)> {
    let Ctx {
        engine,
        index,
        pose_db,
        session,
        push,
        exclude,
    } = *ctx;
    let with_model = |model: PredictionModel| {
        let mut config = engine.config.clone();
        config.predict.model = model;
        Engine {
            index: engine.index.clone(),
            config,
        }
    };
    let mut opts = Options {
        exclude: Some(exclude),
        ..Default::default()
    };
    let eng = match method {
        Method::NoReaction => {
            return Some((
                no_reaction(engine, index, session)?,
                None,
                StageTimings::default(),
            ));
        }
        Method::PoseNearest => {
            let t = Instant::now();
            let e = pose_db.nearest(index, session, exclude)?;
            let cur = react::current_motion(engine, session, index).ok()?;
            let pred = dummy_prediction(&cur);
            let clip = react::continue_from(
                engine,
                index,
                session,
                &cur,
                &pred,
                e,
                engine.config.blend.method,
            );
            let timings = StageTimings {
                retrieve_us: t.elapsed().as_micros() as u64,
                ..Default::default()
            };
            return Some((clip, Some(e), timings));
        }
        Method::RandomInSubset => {
            opts.pick = Pick::Random(seed);
            with_model(PredictionModel::Chain)
        }
        Method::WholeDatabase => {
            opts.search = Search::Whole;
            with_model(PredictionModel::Chain)
        }
        Method::Paper => with_model(PredictionModel::Paper),
        Method::Chain => with_model(PredictionModel::Chain),
        Method::ChainCrossfade => {
            opts.blend = Some(BlendMethod::Crossfade);
            with_model(PredictionModel::Chain)
        }
    };
    let r = react::react(&eng, session, push, &opts).ok()?;
    let event = index
        .events
        .iter()
        .position(|e| e.id == r.retrieval.event_id);
    Some((
        poses_to_clip(session, &r.continuation, r.frame_time),
        event,
        r.timings,
    ))
}

fn dummy_prediction(cur: &react::Current) -> super::predict::Prediction {
    super::predict::Prediction {
        frames: cur.motion.slice(cur.p, cur.motion.frames()),
        momenta: crate::physics::momentum::Samples {
            interval: 1.0,
            start: 0.0,
            joints: cur.motion.joints(),
            values: vec![],
        },
        delta_l: Vec3::ZERO,
    }
}

/// The unperturbed motion after the push: the base capture's frames where the query's history
/// matches a capture in the index (root within 5 cm over the history), else the extrapolation.
fn no_reaction(engine: &Engine, index: &super::Index, session: &Session) -> Option<Clip> {
    let cur = react::current_motion(engine, session, index).ok()?;
    let hist = &cur.motion.slice(0, cur.p + 1);
    let mut best: Option<(f32, usize, usize)> = None;
    for (ci, rec) in index.clips.iter().enumerate() {
        let c = &rec.clip;
        if rec.topology != session.topology
            || (c.frame_time - hist.frame_time).abs() > 1e-5
            || c.frames() <= hist.frames()
        {
            continue;
        }
        for start in 0..c.frames() - hist.frames() {
            let d = (0..hist.frames())
                .step_by(3)
                .map(|k| (c.root_translation[start + k] - hist.root_translation[k]).length())
                .fold(0.0, f32::max);
            if d < 0.05 && best.is_none_or(|b| d < b.0) {
                best = Some((d, ci, start + cur.p));
            }
        }
    }
    let frames = (engine.config.blend.duration / cur.motion.frame_time) as usize + 1;
    Some(match best {
        Some((_, ci, f)) => super::blend::resample_clip(
            &index.clips[ci].clip,
            f as f32 * cur.motion.frame_time,
            cur.motion.frame_time,
            frames,
        ),
        None => cur.motion.slice(cur.p, cur.p + frames),
    })
}

fn poses_to_clip(session: &Session, poses: &[Pose], frame_time: f32) -> Clip {
    Clip {
        skeleton: session.skeleton.clone(),
        frame_time,
        root_translation: poses.iter().map(|p| p.root).collect(),
        rotations: poses
            .iter()
            .flat_map(|p| p.rotations.iter().copied())
            .collect(),
        translations: None,
    }
}

/// Motion-matching-style features at each event's push frame: positions of the feet, hands and
/// head relative to the root and their velocities (× 0.1 s), root velocity, all in the heading
/// frame.
struct PoseFeatures {
    features: Vec<Vec<f32>>,
}

impl PoseFeatures {
    fn build(index: &super::Index) -> Self {
        let features = index
            .events
            .par_iter()
            .map(|e| features_at(&index.clips[e.clip].clip, e.frame))
            .collect();
        Self { features }
    }

    fn nearest(
        &self,
        index: &super::Index,
        session: &Session,
        exclude: &(dyn Fn(usize) -> bool + Sync),
    ) -> Option<usize> {
        let hist = super::session::history_clip(
            &session.skeleton,
            &session.history,
            session.frame_time,
            64,
        )?;
        let q = features_at(&hist, hist.frames() - 1);
        (0..index.events.len())
            .filter(|&e| {
                !exclude(e) && index.clips[index.events[e].clip].topology == session.topology
            })
            .map(|e| {
                (
                    e,
                    self.features[e]
                        .iter()
                        .zip(&q)
                        .map(|(a, b)| (a - b).powi(2))
                        .sum::<f32>(),
                )
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(e, _)| e)
    }
}

fn features_at(clip: &Clip, f: usize) -> Vec<f32> {
    use crate::mocap::names::Role;
    let f = f.clamp(1, clip.frames().saturating_sub(1).max(1));
    if clip.frames() < 2 {
        return vec![];
    }
    let poses = crate::mocap::kinematics::forward_kinematics(&clip.slice(f - 1, f + 1));
    let h = super::heading_at(clip, f);
    let roles = crate::mocap::names::roles(&clip.skeleton);
    let key: Vec<usize> = (0..clip.joints())
        .filter(|&j| matches!(roles[j].0, Role::Foot | Role::Hand | Role::Head))
        .collect();
    let dt = clip.frame_time;
    let mut out = Vec::new();
    let root_v = (poses.position(1, 0) - poses.position(0, 0)) / dt;
    out.extend(h.to_local_dir(root_v * 0.1).to_array());
    for &j in &key {
        let p = poses.position(1, j) - poses.position(1, 0);
        let v = (poses.position(1, j) - poses.position(0, j)) / dt;
        out.extend(h.to_local_dir(p).to_array());
        out.extend(h.to_local_dir(v * 0.1).to_array());
    }
    out
}

/// Turns timed poses back into a clip (for tools and tests).
pub fn clip_of(session: &Session, poses: &[Pose], frame_time: f32) -> Clip {
    poses_to_clip(session, poses, frame_time)
}

/// Frames of a clip as poses (re-exported for tools).
pub fn poses_of(clip: &Clip) -> Vec<Pose> {
    to_poses(clip, 0.0)
}
