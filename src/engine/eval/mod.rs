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

use glam::{Quat, Vec3};
use rayon::prelude::*;
use serde::Serialize;

use super::blend::Layering;
use super::react::{self, Options, Pick, Search};
use super::{
    BlendMethod, Engine, ForceFrame, Perturbation, Pose, PredictionModel, RetrievalConfig, Session,
    StageTimings, to_poses,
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
    /// Subset + eq. 8 with the chain prediction model (momentum through the pivot's subtree,
    /// whole-body turn and root impulse).
    Chain,
    /// The chain prediction, eq. 8 plus the pose term, over the subset and its neighbouring
    /// strength levels ([`crate::engine::RetrievalConfig::default`]), blended as the engine's
    /// configuration says: by default the reaction layered onto the nominal future, which for
    /// the evaluation's short histories is nearly always the motion library's match (a history
    /// holding a whole cycle gets that cycle repeated; [`crate::engine::Layering::Known`]).
    Ours,
    /// [`Method::Ours`] retrieving from every skeleton kind of the database, not only the
    /// query's ([`crate::engine::RetrievalConfig::pool_kinds`]).
    OursPooled,
    /// [`Method::OursReplaced`] with a cross-fade instead of inertialization (to compare
    /// transitions).
    OursCrossfade,
    /// [`Method::Ours`] with the character's motion replaced by the retrieved clip (aligned and
    /// inertialized), never layered: the engine's streamed default before the motion library.
    OursReplaced,
    /// [`Method::Ours`] layered ([`crate::engine::blend::layer`]), the client playing the
    /// query's base capture (a playhead, as in the paper), so the nominal motion is known
    /// instead of matched.
    OursLayeredPlayhead,
    /// [`Method::Ours`] on streamed poses, the push carrying the path the character was going to
    /// follow (its base capture's root, as a game's locomotion controller would know it:
    /// [`crate::engine::Perturbation::intended_path`]).
    OursIntendedPath,
}

impl Method {
    pub const ALL: [Method; 12] = [
        Method::NoReaction,
        Method::RandomInSubset,
        Method::PoseNearest,
        Method::WholeDatabase,
        Method::Paper,
        Method::Chain,
        Method::Ours,
        Method::OursPooled,
        Method::OursCrossfade,
        Method::OursReplaced,
        Method::OursLayeredPlayhead,
        Method::OursIntendedPath,
    ];
    pub fn name(self) -> &'static str {
        match self {
            Method::NoReaction => "no reaction",
            Method::RandomInSubset => "random in subset",
            Method::PoseNearest => "pose nearest neighbour",
            Method::WholeDatabase => "whole database (eq. 8, no subsets)",
            Method::Paper => "paper (subset + eq. 8, ΔL at struck joint)",
            Method::Chain => "subset + eq. 8, chain prediction",
            Method::Ours => {
                "ours (chain + eq. 8 + pose term, neighbour strengths, layered on the library's future)"
            }
            Method::OursPooled => "ours, every skeleton kind pooled",
            Method::OursCrossfade => "ours, retrieved clip cross-faded in",
            Method::OursReplaced => "ours, retrieved clip blended in (no layering)",
            Method::OursLayeredPlayhead => "ours, reaction layered, playhead on the base capture",
            Method::OursIntendedPath => {
                "ours, streamed, with the intended path (base capture's root)"
            }
        }
    }
}

/// Evaluation parameters.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    /// Seconds compared after the push.
    pub window: f32,
    /// Seconds of history given to the query (at most; less when the clip has less).
    pub history: f32,
    /// Queries with less history than this (s) are skipped.
    pub min_history: f32,
    /// At most this many queries (evenly spread over the labelled events); 0 = all.
    pub max_queries: usize,
    pub seed: u64,
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            window: 1.5,
            history: 1.0,
            min_history: 0.4,
            max_queries: 0,
            seed: 1,
        }
    }
}

/// One method's result on one query.
#[derive(Clone, Debug, Serialize)]
pub struct Outcome {
    pub method: Method,
    /// Database id of the query's event.
    pub query: i64,
    /// The query's skeleton kind (topology id).
    pub kind: String,
    /// Whether the retrieved event is of another skeleton kind than the query's.
    pub other_kind: Option<bool>,
    pub mpjpe_cm: f32,
    pub root_cm: f32,
    /// Mean difference (degrees) of the way the body faces ([`metrics::heading_error_deg`]).
    pub heading_deg: f32,
    /// Retrieved event has the query's exertion, strength, direction, motion type.
    pub same_labels: [bool; 4],
    pub smooth_ratio: f32,
    pub skate_cm: f32,
    pub timings: StageTimings,
    pub total_us: u64,
    /// Whether the motion type classified from the history was the query's (methods that
    /// classify).
    pub motion_ok: Option<bool>,
    /// The motion type it classified from the history (methods that classify).
    pub motion: Option<crate::labels::MotionType>,
    /// Whether the continuation's centre of mass, [`WITH_FORCE_S`] after the push, is further
    /// along the push than the unperturbed base capture's (when the query's twin is known).
    pub with_force: Option<bool>,
    /// Whether the retrieved event's outcome (sway, step, stumble, fall) is the query's, when
    /// both are known (physically simulated sets).
    pub same_outcome: Option<bool>,
}

/// Seconds after the push at which "moves with the force" is judged.
pub const WITH_FORCE_S: f32 = 0.5;

/// The ground truth's own figures on one query, for reference.
#[derive(Clone, Debug, Serialize)]
pub struct Reference {
    /// Database id of the query's event (as [`Outcome::query`]).
    pub query: i64,
    /// The query event's motion type label, as the database has it.
    pub label: crate::labels::MotionType,
    pub smooth_ratio: f32,
    pub skate_cm: f32,
    /// The ground truth moves with the force (as [`Outcome::with_force`]).
    pub with_force: Option<bool>,
    /// What the push did in the ground truth, when labelled.
    pub outcome: Option<crate::labels::Outcome>,
    /// The motion the query's history really shows
    /// ([`crate::analysis::motion::WindowTruth`], from the base capture with its context).
    pub window_motion: crate::labels::MotionType,
    /// The analysis classifier's motion type of the history (what the engine uses with
    /// `motion_neighbours = 0`).
    pub classified: crate::labels::MotionType,
}

/// Everything `recoil eval` reports.
#[derive(Clone, Debug, Serialize)]
pub struct EvalReport {
    pub queries: usize,
    pub skipped: usize,
    pub events: usize,
    pub clips: usize,
    pub outcomes: Vec<Outcome>,
    pub references: Vec<Reference>,
    pub window: f32,
    /// The database's skeleton kinds, for the per-kind table.
    pub kinds: Vec<KindInfo>,
    /// The engine's `motion_neighbours` (0: the classifier decides the motion type).
    pub motion_neighbours: usize,
}

/// One skeleton kind of the evaluated database.
#[derive(Clone, Debug, Serialize)]
pub struct KindInfo {
    pub topology: String,
    pub joints: usize,
    /// The name of one of its clips (to tell the kinds apart in a report).
    pub example: String,
    pub events: usize,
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
    let results: Vec<Option<(Vec<Outcome>, Reference)>> = picked
        .par_iter()
        .map(|&q| evaluate_query(engine, &index, q, opts))
        .collect();
    let skipped = results.iter().filter(|r| r.is_none()).count();
    let (outcomes, references): (Vec<Vec<Outcome>>, Vec<Reference>) =
        results.into_iter().flatten().unzip();
    let mut kinds: Vec<KindInfo> = Vec::new();
    for e in &index.events {
        let c = &index.clips[e.clip];
        match kinds.iter_mut().find(|k| k.topology == c.topology) {
            Some(k) => k.events += 1,
            None => kinds.push(KindInfo {
                topology: c.topology.clone(),
                joints: c.clip.joints(),
                example: c.name.clone(),
                events: 1,
            }),
        }
    }
    EvalReport {
        kinds,
        queries: picked.len() - skipped,
        skipped,
        events: index.events.len(),
        clips: index.clips.len(),
        outcomes: outcomes.into_iter().flatten().collect(),
        references,
        window: opts.window,
        motion_neighbours: engine.config.motion_neighbours,
    }
}

fn evaluate_query(
    engine: &Engine,
    index: &super::Index,
    q: usize,
    opts: &EvalOptions,
) -> Option<(Vec<Outcome>, Reference)> {
    let ev = &index.events[q];
    let rec = &index.clips[ev.clip];
    let clip = &rec.clip;
    let dt = clip.frame_time;
    let f = ev.frame;
    let n = (opts.window / dt).round() as usize + 1;
    // Before its push a simulated window is its base capture, so a history longer than the
    // window's own lead-in is read from the base capture (the twin) before the window starts.
    let want = (opts.history / dt) as usize;
    let lead = match index.twins[q] {
        Some((_, tf)) if want > f => (want - f).min(tf.saturating_sub(f)),
        _ => 0,
    };
    let hist = (f + lead).min(want);
    if (hist as f32) * dt < opts.min_history
        || hist < 2
        || f + n > clip.frames()
        || ev.force_heading.length() < 1e-6
    {
        return None;
    }
    let truth = clip.slice(f, f + n);
    let mut session = Session {
        topology: rec.topology.clone(),
        skeleton: clip.skeleton.clone(),
        rig: std::sync::Arc::new(super::Rig::of(&clip.skeleton)),
        body: BodyModel::new(&clip.skeleton, rec.mass, rec.height),
        history: Default::default(),
        playhead: None,
        history_seconds: opts.history as f64 + 0.1,
        frame_time: dt,
        spare: Vec::new(),
    };
    // Frame k of the history, k in −lead..=f (negative: the base capture's, before the window).
    let frame = |k: isize| -> (Vec3, &[Quat]) {
        match (k < 0, index.twins[q]) {
            (true, Some((b, tf))) => {
                let (base, i) = (
                    &index.clips[b].clip,
                    (tf as isize - f as isize + k) as usize,
                );
                (base.root_translation[i], base.frame_rotations(i))
            }
            _ => (
                clip.root_translation[k as usize],
                clip.frame_rotations(k as usize),
            ),
        }
    };
    let first = f as isize - hist as isize;
    for k in first..=f as isize {
        let (root, rotations) = frame(k);
        session
            .push_pose(Pose {
                time: (k - first) as f64 * dt as f64,
                root,
                rotations: rotations.to_vec(),
            })
            .ok()?;
    }
    // The history as the engine's classifier sees it (its `history_seconds`).
    let history = crate::engine::session::history_clip(
        &session.skeleton,
        &session.history,
        dt,
        (engine.config.history_seconds / dt) as usize + 1,
        0,
    );
    let push = Perturbation {
        joint: ev.key.exertion,
        force: ev.force_heading,
        frame: ForceFrame::Heading,
        duration: ev.impulse / ev.force_heading.length(),
        intended_path: Vec::new(),
    };
    // Leave the whole base capture out: every window simulated on it (any push time) and the
    // capture itself, or retrieval finds the same walk pushed a moment earlier.
    let base_of = |e: usize| index.events[e].group.rsplit_once('@').map(|(b, _)| b);
    let base = base_of(q);
    let exclude = |e: usize| {
        index.events[e].group == ev.group
            || (base.is_some() && base_of(e) == base)
            || base.is_some_and(|b| index.clips[index.events[e].clip].name == b)
    };
    // Nor may the base capture (or the query's own clip) be the streamed poses' nominal future.
    let exclude_clip = |c: usize| c == ev.clip || base.is_some_and(|b| index.clips[c].name == b);
    let along = moves_with_force(index, q, &push);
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
            query_clip: ev.clip,
            twin: index.twins[q],
            session: &session,
            push: &push,
            exclude: &exclude,
            exclude_clip: &exclude_clip,
        };
        let (cont, event, timings, motion) = run_method(&ctx, method, opts.seed ^ q as u64)?;
        let total_us = t.elapsed().as_micros() as u64;
        let cont = cont.slice(0, n);
        let same_outcome = event.and_then(|e| Some(index.events[e].outcome? == ev.outcome?));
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
            query: ev.id,
            kind: rec.topology.clone(),
            other_kind: event.map(|e| index.clips[index.events[e].clip].topology != rec.topology),
            mpjpe_cm: metrics::mpjpe_cm(&cont, &truth, &joints),
            root_cm: metrics::root_error_cm(&cont, &truth),
            heading_deg: metrics::heading_error_deg(&cont, &truth),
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
            motion_ok: motion.map(|m| m == ev.key.motion),
            motion,
            with_force: along.as_ref().map(|a| a(&cont)),
            same_outcome,
        });
    }
    let reference = Reference {
        query: ev.id,
        label: ev.key.motion,
        smooth_ratio: metrics::peak_accel(
            &before,
            &truth,
            &joints,
            engine.config.blend.crossfade.max(0.3),
        ) / p99,
        skate_cm: metrics::foot_skate_cm(&truth, &feet, ground, 0.05),
        with_force: along.as_ref().map(|a| a(&truth)),
        outcome: ev.outcome,
        window_motion: window_motion(index, q, hist),
        classified: history.as_ref().map_or(
            engine.config.default_motion,
            crate::analysis::motion::classify_window,
        ),
    };
    Some((out, reference))
}

/// What the `hist` frames before query `q`'s push really show, judged with its clip's own
/// label ([`super::Index::motion_at`]): on its base capture, which has the context before the
/// simulated window began, else on its own clip.
fn window_motion(index: &super::Index, q: usize, hist: usize) -> crate::labels::MotionType {
    let ev = &index.events[q];
    let (clip, f) = index.twins[q].unwrap_or((ev.clip, ev.frame));
    index.motion_at(clip, f, hist as f32 * index.clips[clip].clip.frame_time)
}

/// A judge of "moves with the force" for query `q`: true when a continuation starting at the
/// push frame has its centre of mass further along the push (world, horizontal)
/// [`WITH_FORCE_S`] later than the unperturbed base capture has. `None` when the query has no
/// known twin.
fn moves_with_force<'a>(
    index: &'a super::Index,
    q: usize,
    push: &Perturbation,
) -> Option<impl Fn(&Clip) -> bool + 'a> {
    use crate::mocap::kinematics;
    let ev = &index.events[q];
    let (b, tf) = index.twins[q]?;
    let (base, rec) = (&index.clips[b].clip, &index.clips[ev.clip]);
    let query = &rec.clip;
    let k = (WITH_FORCE_S / base.frame_time).round() as usize;
    if tf + k >= base.frames() || ev.frame >= query.frames() {
        return None;
    }
    let poses = kinematics::forward_kinematics(&query.slice(ev.frame, ev.frame + 1));
    let heading = kinematics::headings(&query.skeleton, &poses)[0];
    let dir = heading
        .to_world_dir(push.force)
        .with_y(0.0)
        .normalize_or_zero();
    let body = BodyModel::new(&query.skeleton, rec.mass, rec.height);
    let com = move |c: &Clip, f: usize| {
        let (p, r) = kinematics::frame_pose(c, f);
        body.com(&p, &r)
    };
    let nominal = com(base, tf + k) - com(base, tf);
    Some(move |c: &Clip| {
        let k = k.min(c.frames().saturating_sub(1));
        let moved = com(c, k) - com(c, 0);
        (moved - nominal).dot(dir) > 0.0
    })
}

/// What every method of one query shares.
struct Ctx<'a> {
    engine: &'a Engine,
    index: &'a super::Index,
    /// The query's own clip (never the "unperturbed" one).
    query_clip: usize,
    /// The query's unperturbed twin (base capture, frame), when known.
    twin: Option<(usize, usize)>,
    session: &'a Session,
    push: &'a Perturbation,
    exclude: &'a (dyn Fn(usize) -> bool + Sync),
    exclude_clip: &'a (dyn Fn(usize) -> bool + Sync),
}

/// Runs one method; returns its continuation, the retrieved event (if any), the timings and the
/// motion type it classified (if it did).
fn run_method(
    ctx: &Ctx,
    method: Method,
    seed: u64,
) -> Option<(
    Clip,
    Option<usize>,
    StageTimings,
    Option<crate::labels::MotionType>,
)> {
    let Ctx {
        engine,
        index,
        query_clip,
        twin,
        session,
        push,
        exclude,
        exclude_clip,
    } = *ctx;
    let with = |model: PredictionModel, retrieval: RetrievalConfig| {
        let mut config = engine.config.clone();
        config.predict.model = model;
        config.retrieval = retrieval;
        // The paper as it is: the retrieved clip's own path, not steered by the force.
        config.response.enabled = method != Method::Paper;
        config.blend.layer = match method {
            Method::Ours | Method::OursPooled | Method::OursIntendedPath => {
                engine.config.blend.layer
            }
            Method::OursLayeredPlayhead => Layering::Playhead,
            _ => Layering::Never,
        };
        Engine {
            index: engine.index.clone(),
            config,
        }
    };
    let mut opts = Options {
        exclude: Some(exclude),
        exclude_clip: Some(exclude_clip),
        ..Default::default()
    };
    let eng = match method {
        Method::NoReaction => {
            return Some((
                no_reaction(engine, index, session, query_clip, exclude_clip)?,
                None,
                StageTimings::default(),
                None,
            ));
        }
        Method::PoseNearest => {
            let t = Instant::now();
            let cur =
                react::current_motion(engine, session, index, exclude_clip, &[], None).ok()?;
            let e = pose_nearest(index, session, &cur, exclude)?;
            let pred = dummy_prediction(&cur);
            let replace = with(PredictionModel::Chain, RetrievalConfig::PAPER);
            let clip = super::continuation::continue_from(
                &replace,
                index,
                session,
                &cur,
                &pred,
                e,
                engine.config.blend.method,
                None,
            );
            let timings = StageTimings {
                retrieve_us: t.elapsed().as_micros() as u64,
                ..Default::default()
            };
            return Some((clip, Some(e), timings, None));
        }
        Method::RandomInSubset => {
            opts.pick = Pick::Random(seed);
            with(PredictionModel::Chain, RetrievalConfig::PAPER)
        }
        Method::WholeDatabase => {
            opts.search = Search::Whole;
            with(PredictionModel::Chain, RetrievalConfig::PAPER)
        }
        Method::Paper => with(PredictionModel::Paper, RetrievalConfig::PAPER),
        Method::Chain => with(PredictionModel::Chain, RetrievalConfig::PAPER),
        Method::Ours => with(PredictionModel::Chain, engine.config.retrieval.clone()),
        Method::OursPooled => with(
            PredictionModel::Chain,
            RetrievalConfig {
                pool_kinds: true,
                ..engine.config.retrieval.clone()
            },
        ),
        Method::OursCrossfade => {
            opts.blend = Some(BlendMethod::Crossfade);
            with(PredictionModel::Chain, engine.config.retrieval.clone())
        }
        Method::OursReplaced | Method::OursLayeredPlayhead | Method::OursIntendedPath => {
            with(PredictionModel::Chain, engine.config.retrieval.clone())
        }
    };
    let played;
    let session = match (method, twin) {
        (Method::OursLayeredPlayhead, Some((clip, frame))) => {
            played = Session {
                playhead: Some(super::Playhead {
                    clip,
                    time: frame as f32 * index.clips[clip].clip.frame_time,
                    frame_time: None,
                }),
                ..session.clone()
            };
            &played
        }
        _ => session,
    };
    let with_path;
    let push = match (method, twin) {
        (Method::OursIntendedPath, Some((clip, frame))) => {
            with_path = Perturbation {
                intended_path: base_path(
                    &index.clips[clip].clip,
                    frame,
                    eng.config.predict.horizon,
                ),
                ..push.clone()
            };
            &with_path
        }
        _ => push,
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
        Some(r.motion),
    ))
}

/// The root path of `clip` after frame `f`: the frames nearest every 0.1 s up to `horizon` s
/// (as far as the clip goes), timed from frame `f`.
fn base_path(clip: &Clip, f: usize, horizon: f32) -> Vec<super::nominal::PathPoint> {
    let dt = clip.frame_time;
    (1..=(horizon / 0.1).round() as usize)
        .map(|k| ((k as f32 * 0.1 / dt).round() as usize).max(1))
        .take_while(|&k| f + k < clip.frames())
        .map(|k| super::nominal::PathPoint {
            time: k as f32 * dt,
            position: clip.root_translation[f + k],
        })
        .collect()
}

fn dummy_prediction(cur: &react::Current) -> super::predict::Prediction {
    super::predict::Prediction {
        frames: cur.motion.slice(cur.p, cur.end),
        momenta: crate::physics::momentum::Samples {
            interval: 1.0,
            start: 0.0,
            joints: cur.motion.joints(),
            values: vec![],
        },
        delta_l: Vec3::ZERO,
    }
}

/// The unperturbed motion after the push: the frames of an unlabelled capture (never the
/// query's own clip, nor a simulated window) whose root matches the query's history within 5 cm,
/// else the extrapolated nominal motion.
fn no_reaction(
    engine: &Engine,
    index: &super::Index,
    session: &Session,
    query_clip: usize,
    exclude_clip: &(dyn Fn(usize) -> bool + Sync),
) -> Option<Clip> {
    let cur = react::current_motion(engine, session, index, exclude_clip, &[], None).ok()?;
    let hist = &cur.motion.slice(cur.start, cur.p + 1);
    let mut simulated = vec![false; index.clips.len()];
    for e in index.events.iter().filter(|e| e.labelled) {
        simulated[e.clip] = true;
    }
    let mut best: Option<(f32, usize, usize)> = None;
    for (ci, rec) in index.clips.iter().enumerate() {
        let c = &rec.clip;
        if ci == query_clip
            || simulated[ci]
            || rec.topology != session.topology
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
                best = Some((d, ci, start + (cur.p - cur.start)));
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

/// The event whose pose features at its push frame are nearest the character's now, over every
/// event of the skeleton kind (motion matching with no force at all).
fn pose_nearest(
    index: &super::Index,
    session: &Session,
    cur: &react::Current,
    exclude: &(dyn Fn(usize) -> bool + Sync),
) -> Option<usize> {
    let q = super::features::pose_features(&cur.motion, cur.p);
    (0..index.events.len())
        .filter(|&e| !exclude(e) && index.clips[index.events[e].clip].topology == session.topology)
        .map(|e| (e, super::features::distance2(&q, &index.pose_features[e])))
        .filter(|(_, d)| d.is_finite())
        .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
        .map(|(e, _)| e)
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

/// Turns timed poses back into a clip (for tools and tests).
pub fn clip_of(session: &Session, poses: &[Pose], frame_time: f32) -> Clip {
    poses_to_clip(session, poses, frame_time)
}

/// Frames of a clip as poses (re-exported for tools).
pub fn poses_of(clip: &Clip) -> Vec<Pose> {
    to_poses(clip, 0.0)
}
