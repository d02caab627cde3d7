//! One push, end to end: current motion → classify → predict → locate → retrieve → blend.

use glam::Vec3;
use std::borrow::Cow;
use std::sync::Arc;
use std::time::Instant;

use super::blend::BlendMethod;
use super::continuation;
use super::index::{Index, Subset, Subsets};
use super::nominal;
use super::predict::{self, Push};
use super::retrieve::{self, Candidate, Query};
use super::session::{self, Session};
use super::{
    Engine, EngineError, ForceFrame, Perturbation, Reaction, Retrieval, Rig, StageTimings,
    heading_with, micros, subset_key, to_poses, validate_perturbation,
};
use crate::labels::{MotionType, SubsetKey};
use crate::mocap::Clip;

/// Where to search.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Search {
    /// The located subset (the paper).
    #[default]
    Subset,
    /// Every event of the skeleton kind, no subsets (a baseline).
    Whole,
}

/// Which candidate to take.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Pick {
    /// The best by eq. 8.
    #[default]
    Best,
    /// A random one of the searched set (a baseline), from this seed.
    Random(u64),
}

/// Knobs for evaluation; the server uses the defaults.
#[derive(Default)]
pub struct Options<'a> {
    pub search: Search,
    pub pick: Pick,
    /// Events (positions in the index) that may not be retrieved.
    pub exclude: Option<&'a (dyn Fn(usize) -> bool + Sync)>,
    /// Clips (positions in the index) whose motion may not be the streamed poses' nominal
    /// future ([`super::library`]).
    pub exclude_clip: Option<&'a (dyn Fn(usize) -> bool + Sync)>,
    /// Use this motion type instead of classifying the history.
    pub motion: Option<MotionType>,
    /// Use this blend method instead of the configured one.
    pub blend: Option<BlendMethod>,
    /// Choose the library's match among this many captures instead of
    /// [`super::PredictConfig::library_consensus`] (the server takes 1 under load:
    /// `limits.brownout_in_flight`).
    pub library_consensus: Option<usize>,
}

/// The character's motion around the push: history from frame `start` up to frame `p`,
/// nominal future after it up to frame `end` (exclusive). A played clip long enough after the
/// playhead is borrowed whole, not copied (`start`..`end` is then the window a copy would hold).
pub(crate) struct Current<'a> {
    pub motion: Cow<'a, Clip>,
    pub start: usize,
    pub p: usize,
    pub end: usize,
    /// The played clip's motion type: `Some` exactly when the session has a playhead (and so
    /// the nominal future is the clip's own).
    pub known_type: Option<MotionType>,
    /// The rig of `motion`'s skeleton.
    pub rig: Arc<Rig>,
    /// Where the frames after `p` come from.
    pub future: Future,
    /// How far the client's intended path moved the root from the guessed future's, frame by
    /// frame from `p` (horizontal; empty when it did not, [`nominal::follow_path`]). The
    /// guessed future's feet stand still where it put them; shifted, they slide with the path,
    /// so the feet's contacts are read with the shift taken back.
    pub path_shift: Vec<Vec3>,
}

/// Where the character's nominal future (the frames after the push) comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Future {
    /// The played clip's own frames (a playhead).
    Played,
    /// The motion library's nearest capture ([`super::library`]).
    Library,
    /// The last locomotion cycle repeated ([`nominal::periodic_onto`]).
    Periodic,
    /// Constant velocities ([`predict::extrapolate_onto`]).
    Velocities,
}

/// `plan`: the client's intended path, which a streamed character's guessed future is matched
/// to ([`super::library::planned_features`]); `consensus`: the captures its library match is
/// chosen among (`None`: [`super::PredictConfig::library_consensus`]).
pub(crate) fn current_motion<'a>(
    engine: &Engine,
    session: &Session,
    index: &'a Index,
    exclude_clip: &(dyn Fn(usize) -> bool + Sync),
    plan: &[nominal::PathPoint],
    consensus: Option<usize>,
) -> Result<Current<'a>, EngineError> {
    // What the prediction and the continuation read after the push (frames beyond are never
    // read, so none is made).
    let horizon = engine
        .config
        .predict
        .horizon
        .max(engine.config.blend.duration);
    if let Some(ph) = &session.playhead {
        let rec = index
            .clips
            .get(ph.clip)
            .ok_or_else(|| EngineError::NoData("the playhead's clip is gone".into()))?;
        let clip = &rec.clip;
        let dt = clip.frame_time;
        let p = ((ph.time / dt).round() as usize).min(clip.frames() - 1);
        let back = (engine.config.history_seconds / dt) as usize;
        let start = p.saturating_sub(back);
        let end = p + extension_need(horizon, dt) + 1;
        let rig = index.rigs[ph.clip].clone();
        let played_type = index.motion_at(ph.clip, p, crate::store::prepare::EVENT_MOTION_S);
        let (window, at) = match ph.frame_time.filter(|ft| (ft / dt - 1.0).abs() > 1e-3) {
            // The clip around the playhead resampled at the client's rate.
            Some(ft) => {
                let now = ph.time.min(clip.duration());
                let back = ((engine.config.history_seconds / ft) as usize).min((now / ft) as usize);
                let first = now - back as f32 * ft;
                let wanted = back + extension_need(horizon, ft) + 1;
                let inside = ((clip.duration() - first) / ft + 1e-3) as usize + 1;
                let resampled = super::blend::resample_clip(clip, first, ft, wanted.min(inside));
                (resampled, back)
            }
            None if end <= clip.frames() => {
                return Ok(Current {
                    motion: Cow::Borrowed(clip),
                    start,
                    p,
                    end,
                    known_type: Some(played_type),
                    rig,
                    future: Future::Played,
                    path_shift: Vec::new(),
                });
            }
            None => (clip.slice(start, end), p - start),
        };
        // A window that ends right after the playhead is extended by extrapolation.
        let (motion, p, _) = extend(window, at, horizon, engine, &rig, None);
        return Ok(Current {
            end: motion.frames(),
            motion: Cow::Owned(motion),
            start: 0,
            p,
            known_type: Some(played_type),
            rig,
            future: Future::Played,
            path_shift: Vec::new(),
        });
    }
    let dt = session.stream_frame_time();
    let max = (engine.config.history_seconds / dt) as usize + 1;
    let room = extension_need(horizon, dt);
    let hist = session::history_clip(&session.skeleton, &session.history, dt, max, room)
        .ok_or_else(|| {
            EngineError::NoData(
                "no poses received yet: stream the character's pose before pushing it".into(),
            )
        })?;
    let p = hist.frames() - 1;
    let library = LibrarySearch {
        index,
        topology: &session.topology,
        exclude: exclude_clip,
        plan: (!plan.is_empty()).then(|| super::library::Plan {
            path: plan,
            from: p,
            now: hist.root_translation[p],
        }),
        consensus: consensus.unwrap_or(engine.config.predict.library_consensus),
    };
    let (motion, p, future) = extend(hist, p, horizon, engine, &session.rig, Some(library));
    Ok(Current {
        end: motion.frames(),
        motion: Cow::Owned(motion),
        start: 0,
        p,
        known_type: None,
        rig: session.rig.clone(),
        future,
        path_shift: Vec::new(),
    })
}

/// Where [`extend`] may look for a streamed character's future: the index's motion library,
/// the session's skeleton kind, and the clips it must not use.
struct LibrarySearch<'a> {
    index: &'a Index,
    topology: &'a str,
    exclude: &'a (dyn Fn(usize) -> bool + Sync),
    plan: Option<super::library::Plan<'a>>,
    /// Captures the match is chosen among ([`super::PredictConfig::library_consensus`]).
    consensus: usize,
}

/// `motion` with at least `horizon` seconds after frame `p`: a stored clip's own future, else
/// the last locomotion cycle repeated ([`nominal::periodic`], when
/// [`super::PredictConfig::periodic_nominal`] and the history has a cycle: the character's own
/// style), else what the library's nearest capture did next (with `library` given and
/// [`super::PredictConfig::library_nominal`]: [`super::library`]), else constant velocities
/// ([`predict::extrapolate`]). When `library` carries the client's planned path, the library
/// (matched to the path, [`super::library::planned_features`]) comes before the last cycle.
fn extend(
    motion: Clip,
    p: usize,
    horizon: f32,
    engine: &Engine,
    rig: &Rig,
    library: Option<LibrarySearch>,
) -> (Clip, usize, Future) {
    let cfg = &engine.config.predict;
    let need = extension_need(horizon, motion.frame_time);
    let last = motion.frames() - 1;
    let have = last - p;
    if have >= need {
        return (motion, p, Future::Played);
    }
    // The last cycle repeated, when the history has one.
    let periodic = |motion: &Clip| {
        if !cfg.periodic_nominal {
            return None;
        }
        let lag = nominal::find_period(motion, last)?;
        Some((
            lag,
            nominal::cycle_turn_with(&rig.heading, motion, last, lag),
        ))
    };
    // A planned path is matched in the library first: the last cycle repeated knows nothing
    // of where the path turns or stops.
    let planned = cfg.library_nominal && library.as_ref().is_some_and(|l| l.plan.is_some());
    if !planned && let Some((lag, turn)) = periodic(&motion) {
        return (
            nominal::periodic_onto(motion, last, need - have, lag, turn),
            p,
            Future::Periodic,
        );
    }
    if let Some(lib) = library.filter(|_| cfg.library_nominal)
        && let Some(m) = match (lib.plan, lib.consensus) {
            (None, n) if n > 1 => {
                let near = lib.index.library.match_frame_k(
                    lib.topology,
                    rig,
                    &motion,
                    last,
                    None,
                    n,
                    lib.exclude,
                );
                super::library::consensus(lib.index, &near, cfg.library_consensus_weight)
            }
            (plan, _) => {
                lib.index
                    .library
                    .match_frame(lib.topology, rig, &motion, last, plan, lib.exclude)
            }
        }
    {
        let future = super::library::continue_onto(
            lib.index,
            motion,
            last,
            need - have,
            rig,
            lib.topology,
            m,
            lib.exclude,
            lib.plan,
            engine.config.blend.half_life,
        );
        return (future, p, Future::Library);
    }
    if planned && let Some((lag, turn)) = periodic(&motion) {
        return (
            nominal::periodic_onto(motion, last, need - have, lag, turn),
            p,
            Future::Periodic,
        );
    }
    (
        predict::extrapolate_onto(motion, need - have, cfg.nominal_decay),
        p,
        Future::Velocities,
    )
}

/// Frames [`extend`] wants after the push.
fn extension_need(horizon: f32, frame_time: f32) -> usize {
    (horizon / frame_time).ceil() as usize + 1
}

/// The motion type of the history (up to the push): the analysis classifier on the last
/// `history_seconds`; a history shorter than half a second says nothing, so a played clip's own
/// type (or the configured default) is used.
pub(crate) fn classify(
    engine: &Engine,
    cur: &Current,
    q_pose: &[f32],
    index: &Index,
    topology: &str,
    exclude: &(dyn Fn(usize) -> bool + Sync),
) -> MotionType {
    if let Some(t) = cur.known_type {
        return t;
    }
    let k = engine.config.motion_neighbours;
    if k > 0
        && let Some(t) = neighbour_vote(index, topology, q_pose, k, exclude)
    {
        return t;
    }
    // The history's frames, read in place.
    if (cur.p - cur.start) as f32 * cur.motion.frame_time < 0.5 {
        return engine.config.default_motion;
    }
    crate::analysis::motion::classify_frames_with(
        &cur.rig.window,
        &cur.motion,
        cur.start..cur.p + 1,
    )
}

/// The motion type most of the `k` database events nearest in pose features `q`
/// ([`super::features`]) have; ties go to the type of the nearest. `None` when the skeleton kind
/// has fewer than `k` events.
fn neighbour_vote(
    index: &Index,
    topology: &str,
    q: &[f32],
    k: usize,
    exclude: &(dyn Fn(usize) -> bool + Sync),
) -> Option<MotionType> {
    let mut near: Vec<(f32, MotionType)> = index
        .events
        .iter()
        .zip(&index.pose_features)
        .enumerate()
        .filter(|(i, (e, _))| !exclude(*i) && index.clips[e.clip].topology == topology)
        .map(|(_, (e, f))| (super::features::distance2(q, f), e.key.motion))
        .filter(|(d, _)| d.is_finite())
        .collect();
    if near.len() < k {
        return None;
    }
    near.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
    near.truncate(k);
    near.sort_by(|a, b| a.0.total_cmp(&b.0));
    let count = |t: MotionType| near.iter().filter(|n| n.1 == t).count();
    let top = near.iter().map(|n| count(n.1)).max()?;
    near.iter().find(|n| count(n.1) == top).map(|n| n.1)
}

/// Answers one push.
pub fn react(
    engine: &Engine,
    session: &Session,
    push: &Perturbation,
    opts: &Options,
) -> Result<Reaction, EngineError> {
    validate_perturbation(push, session.body.total_mass)?;
    let index = engine.index.load();
    let mut timings = StageTimings::default();
    let t = Instant::now();
    let no_clip_excluded = |_: usize| false;
    let mut cur = current_motion(
        engine,
        session,
        &index,
        opts.exclude_clip.unwrap_or(&no_clip_excluded),
        &push.intended_path,
        opts.library_consensus,
    )?;
    // The client's own plan for its character replaces the guessed future's path (a played
    // clip's future is the capture's, known already).
    if !push.intended_path.is_empty() && cur.known_type.is_none() {
        let p = cur.p;
        let guessed = cur.motion.root_translation[p..].to_vec();
        nominal::follow_path(cur.motion.to_mut(), p, &push.intended_path);
        cur.path_shift = cur.motion.root_translation[p..]
            .iter()
            .zip(&guessed)
            .map(|(now, was)| (*now - *was).with_y(0.0))
            .collect();
    }
    timings.motion_us = micros(t);
    let no_exclusion = |_: usize| false;
    let exclude = opts.exclude.unwrap_or(&no_exclusion);
    let t = Instant::now();
    // The pose features at the push: the motion-type vote and the pose term both use them.
    let rc = &engine.config.retrieval;
    let vote =
        opts.motion.is_none() && cur.known_type.is_none() && engine.config.motion_neighbours > 0;
    let q_pose = if rc.pose_weight > 0.0 || rc.balance_weight > 0.0 || vote {
        super::features::pose_features_with(&cur.rig, &cur.motion, cur.p)
    } else {
        Vec::new()
    };
    let motion_type = opts
        .motion
        .unwrap_or_else(|| classify(engine, &cur, &q_pose, &index, &session.topology, exclude));
    timings.classify_us = micros(t);

    let t = Instant::now();
    let heading = heading_with(&cur.rig.heading, &cur.motion, cur.p);
    let (force_world, force_heading) = match push.frame {
        ForceFrame::World => (push.force, heading.to_local_dir(push.force)),
        ForceFrame::Heading => (heading.to_world_dir(push.force), push.force),
    };
    let joint = cur.rig.joint(push.joint).ok_or_else(|| {
        EngineError::NoData(format!(
            "this skeleton kind has no joint for {}",
            push.joint
        ))
    })?;
    let body = &session.body;
    let world_push = Push {
        joint,
        force: force_world,
        duration: push.duration,
    };
    let prediction = predict::predict_with(
        &cur.rig.heading,
        &cur.motion,
        cur.p,
        body,
        &world_push,
        &engine.config.predict,
    );
    timings.predict_us = micros(t);

    let t = Instant::now();
    let want = subset_key(
        motion_type,
        push.joint,
        force_heading,
        push.duration,
        body.total_mass,
    );
    let whole;
    // A motion type the session's kind holds no pushes of (a jump on a kind captured walking and
    // running) is looked for in every kind's, carried onto this one, before another motion's.
    let has_motion = |subsets: &Subsets| {
        super::index::of_topology(subsets, &session.topology)
            .any(|(k, s)| k.motion == want.motion && s.events.iter().any(|&e| !exclude(e)))
    };
    let pooled = rc.pool_kinds
        || (rc.pool_missing_motion
            && opts.search == Search::Subset
            && !has_motion(&index.subsets)
            && has_motion(index.subsets_for(true)));
    let subsets = index.subsets_for(pooled);
    let (key, subset) = match opts.search {
        Search::Subset => retrieve::locate_with(subsets, &session.topology, want, exclude)
            .ok_or_else(|| {
                EngineError::NoData(format!(
                    "the database has no perturbation events for skeleton kind {}",
                    session.topology
                ))
            })?,
        Search::Whole => {
            whole = retrieve::whole_database(subsets, &session.topology, None);
            (want, &whole)
        }
    };

    // The neighbouring strength levels, when configured (not for the whole-database search).
    let neighbours: Vec<(SubsetKey, &Subset)> = match (opts.search, rc.neighbour_cost) {
        (Search::Subset, Some(_)) => {
            retrieve::neighbours(subsets, &session.topology, key).collect()
        }
        _ => Vec::new(),
    };
    timings.locate_us = micros(t);

    let t = Instant::now();
    let query = Query::new(&prediction.momenta, weights(engine, session));
    // Where the push leaves the character's balance (the balance term), from the pose
    // features at the push and the push's velocity change.
    let q_balance = (rc.balance_weight > 0.0)
        .then(|| {
            let dv = force_heading * push.duration / body.total_mass.max(1.0);
            super::features::balance_features(&cur.rig, &q_pose, dv)
        })
        .flatten();
    let top = engine.config.runner_ups + 1;
    // Layering needs an event with an unperturbed twin: prefer those, when there are any.
    let needs_twin = |e: usize| exclude(e) || index.twins[e].is_none();
    let rank = |exclude: &(dyn Fn(usize) -> bool + Sync)| match opts.pick {
        Pick::Best if rc.pose_weight == 0.0 && q_balance.is_none() && neighbours.is_empty() => {
            retrieve::scan(&query, subset, top, exclude)
        }
        Pick::Best => {
            // The pose and balance terms of event `e`.
            let extra_cost = |e: usize| {
                let balance = match (&q_balance, &index.balance[e]) {
                    (Some(q), Some(b)) => rc.balance_weight * super::features::distance2(q, b),
                    _ => 0.0,
                };
                let pose = if rc.pose_weight == 0.0 {
                    0.0
                } else {
                    let d2 = super::features::distance2(&q_pose, &index.pose_features[e]);
                    // Features of another layout (should not happen within a topology) cost a
                    // lot but stay comparable.
                    rc.pose_weight * if d2.is_finite() { d2 } else { 100.0 }
                };
                pose + balance
            };
            let mut all = retrieve::scan_with(&query, subset, top, exclude, &extra_cost);
            let cost = rc.neighbour_cost.unwrap_or(0.0);
            for (_, s) in &neighbours {
                // What the neighbours must beat to matter: the `top`-th best so far (`all` is
                // ranked, best first).
                let floor = all
                    .get(top.saturating_sub(1))
                    .filter(|_| top > 0)
                    .map_or(f32::NEG_INFINITY, |c| c.rank());
                all.extend(retrieve::scan_above(
                    &query,
                    s,
                    top,
                    exclude,
                    &|e| extra_cost(e) + cost,
                    floor,
                ));
                all = retrieve::best_of(all, top);
            }
            retrieve::best_of(all, top)
        }
        Pick::Random(seed) => random_pick(&query, subset, seed, exclude),
    };
    let mut ranked = if continuation::layering(engine, &cur) {
        rank(&needs_twin)
    } else {
        Vec::new()
    };
    if ranked.is_empty() {
        ranked = rank(exclude);
    }
    let best = *ranked
        .first()
        .ok_or_else(|| EngineError::NoData(format!("subset {key} has no candidate left")))?;
    timings.retrieve_us = micros(t);

    let t = Instant::now();
    let continuation = continuation::continue_from(
        engine,
        &index,
        session,
        &cur,
        &prediction,
        best.event,
        opts.blend.unwrap_or(engine.config.blend.method),
        Some(&world_push),
    );
    timings.blend_us = micros(t);

    let ev = &index.events[best.event];
    let rec = &index.clips[ev.clip];
    let retrieval = Retrieval {
        clip_id: rec.id,
        clip_name: rec.name.clone(),
        event_id: ev.id,
        event_frame: ev.frame,
        subset: key,
        fallback_from: (key != want && opts.search == Search::Subset).then_some(want),
        score: best.score,
        cost: best.cost,
        candidates: subset.events.len()
            + neighbours
                .iter()
                .map(|(_, s)| s.events.len())
                .sum::<usize>(),
        runner_ups: ranked
            .iter()
            .skip(1)
            .map(|c| super::RunnerUp {
                event_id: index.events[c.event].id,
                score: c.score,
                cost: c.cost,
            })
            .collect(),
        layered: continuation::layering(engine, &cur) && index.twins[best.event].is_some(),
    };
    let t0 = session.current().map_or(0.0, |p| p.time);
    Ok(Reaction {
        predicted: to_poses(&prediction.frames, t0),
        continuation: to_poses(&continuation, t0),
        frame_time: cur.motion.frame_time,
        retrieval,
        motion: motion_type,
        delta_l: prediction.delta_l,
        timings,
    })
}

/// Joint weights for the session's skeleton.
pub(crate) fn weights(engine: &Engine, session: &Session) -> Vec<f32> {
    let massive: Vec<bool> = session.body.segments.iter().map(|s| s.mass > 0.0).collect();
    retrieve::joint_weights(
        &session.skeleton.depths(),
        &massive,
        engine.config.weight_sigma,
    )
}

fn random_pick(
    query: &Query,
    subset: &super::index::Subset,
    seed: u64,
    exclude: &(dyn Fn(usize) -> bool + Sync),
) -> Vec<Candidate> {
    use rand::{Rng, SeedableRng};
    let allowed: Vec<usize> = (0..subset.events.len())
        .filter(|&i| !exclude(subset.events[i]))
        .collect();
    if allowed.is_empty() {
        return vec![];
    }
    let i = allowed[rand_chacha::ChaCha8Rng::seed_from_u64(seed).random_range(0..allowed.len())];
    vec![Candidate {
        event: subset.events[i],
        score: query.score(subset, i),
        cost: 0.0,
    }]
}
