//! STAND-IN for `crate::engine` (issue 5), used until the real engine lands on main.
//!
//! Same names and signatures as the engine API the lead specified, so the server compiles
//! against either; `server::engine` re-exports this module now and `crate::engine` later. It does
//! no momentum analysis: the prediction carries the pose forward with the root's linear impulse
//! F·Δt/m, the "retrieval" takes the first event of the requested subset (or the nearest
//! non-empty one), and the continuation replays that event's clip from its push frame, aligned to
//! the character (ground position and heading) and cross-faded from the current pose, so it joins
//! the current motion without a jump.

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Instant;

use glam::{Quat, Vec3};

use crate::engine::index::{Index, IndexHandle};
use crate::labels::{Direction, Exertion, MotionType, Strength, SubsetKey};

/// Engine settings.
#[derive(Clone, Debug)]
pub struct EngineConfig {
    /// Predicted frames per reaction (K).
    pub predicted_frames: usize,
    /// Seconds of continuation per reaction.
    pub continuation_seconds: f32,
    /// Seconds of the cross-fade from the current pose onto the retrieved clip.
    pub blend_seconds: f32,
}

impl Default for EngineConfig {
    fn default() -> Self {
        Self {
            predicted_frames: 46,
            continuation_seconds: 1.5,
            blend_seconds: 0.25,
        }
    }
}

/// A pose: seconds, metres, local rotations in skeleton order.
#[derive(Clone, Debug, PartialEq)]
pub struct Pose {
    pub time: f64,
    pub root: Vec3,
    pub rotations: Vec<Quat>,
}

/// The frame a force is given in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ForceFrame {
    World,
    Heading,
}

/// A push: where, how hard (N), in which frame, for how long (s).
#[derive(Clone, Debug)]
pub struct Perturbation {
    pub joint: Exertion,
    pub force: Vec3,
    pub frame: ForceFrame,
    pub duration: f32,
}

/// Engine errors.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error("{0}")]
    InvalidInput(String),
    #[error("{0}")]
    NoData(String),
}

/// A runner-up candidate of a retrieval.
#[derive(Clone, Debug)]
pub struct Candidate {
    pub clip_id: i64,
    pub event_id: i64,
    pub score: f32,
}

/// What was retrieved.
#[derive(Clone, Debug)]
pub struct Retrieval {
    pub clip_id: i64,
    pub clip_name: String,
    pub event_id: i64,
    pub subset: SubsetKey,
    pub score: f32,
    /// The subset requested, when it was empty and `subset` is its nearest neighbour.
    pub fallback: Option<SubsetKey>,
    pub runner_ups: Vec<Candidate>,
}

/// Microseconds per stage.
#[derive(Clone, Copy, Debug, Default)]
pub struct StageTimings {
    pub predict_us: u32,
    pub locate_us: u32,
    pub retrieve_us: u32,
    pub blend_us: u32,
}

/// The answer to a perturbation.
#[derive(Clone, Debug)]
pub struct Reaction {
    pub predicted: Vec<Pose>,
    pub continuation: Vec<Pose>,
    pub frame_time: f32,
    pub retrieval: Retrieval,
    pub timings: StageTimings,
}

/// The synthesis engine over a shared index.
#[derive(Debug)]
pub struct Engine {
    index: Arc<IndexHandle>,
    config: EngineConfig,
}

/// A character's state: recent poses, or a playhead on a database clip.
#[derive(Clone, Debug)]
pub struct Session {
    topology: String,
    joints: usize,
    mass: f32,
    history: VecDeque<Pose>,
    playhead: Option<(i64, f64)>,
}

const HISTORY: usize = 64;

impl Session {
    /// Appends a pose (joint count checked).
    pub fn push_pose(&mut self, pose: Pose) -> Result<(), EngineError> {
        if pose.rotations.len() != self.joints {
            return Err(EngineError::InvalidInput(format!(
                "pose has {} rotations, skeleton has {} joints",
                pose.rotations.len(),
                self.joints
            )));
        }
        if self.history.len() == HISTORY {
            self.history.pop_front();
        }
        self.history.push_back(pose);
        self.playhead = None;
        Ok(())
    }

    /// The character now plays database clip `clip_id` at `time` seconds.
    pub fn set_playhead(&mut self, clip_id: i64, time: f64) {
        self.playhead = Some((clip_id, time));
    }
}

impl Engine {
    pub fn new(index: Arc<IndexHandle>, config: EngineConfig) -> Self {
        Self { index, config }
    }

    /// Opens a session for a skeleton kind present in the index.
    pub fn session(&self, topology: &str, mass: f32, _height: f32) -> Result<Session, EngineError> {
        let index = self.index.load();
        let skel = index
            .skeletons
            .get(topology)
            .ok_or_else(|| EngineError::NoData(format!("no skeleton kind {topology:?}")))?;
        Ok(Session {
            topology: topology.to_string(),
            joints: skel.len(),
            mass,
            history: VecDeque::new(),
            playhead: None,
        })
    }

    /// Reacts to a push.
    pub fn react(&self, s: &Session, p: &Perturbation) -> Result<Reaction, EngineError> {
        let t0 = Instant::now();
        let index = self.index.load();
        let (current, motion) = current_pose(&index, s)?;
        let yaw = yaw_of(current.rotations[0]);
        let heading = Quat::from_rotation_y(yaw);
        let force_world = match p.frame {
            ForceFrame::World => p.force,
            ForceFrame::Heading => heading * p.force,
        };
        let force_heading = heading.inverse() * force_world;
        let dt = 1.0 / 30.0;
        let v = force_world * p.duration / s.mass.max(1.0);
        let predicted = (1..=self.config.predicted_frames)
            .map(|i| {
                let t = i as f32 * dt;
                let mut q = current.clone();
                q.time += t as f64;
                q.root += v * t * (-t / 0.5).exp();
                q
            })
            .collect();
        let t1 = Instant::now();
        let wanted = SubsetKey {
            motion,
            exertion: p.joint,
            strength: Strength::of_impulse(force_world.length() * p.duration, s.mass),
            direction: Direction::of_force(force_heading),
        };
        let (key, sub) = locate(&index, &s.topology, wanted)?;
        let t2 = Instant::now();
        let event = &index.events[sub.events[0]];
        let runner_ups = sub.events[1..sub.events.len().min(4)]
            .iter()
            .map(|&e| Candidate {
                clip_id: index.clips[index.events[e].clip].id,
                event_id: index.events[e].id,
                score: 0.5,
            })
            .collect();
        let t3 = Instant::now();
        let rec = &index.clips[event.clip];
        let continuation = blend(&self.config, &current, yaw, &rec.clip, event.frame);
        let t4 = Instant::now();
        let us = |a: Instant, b: Instant| (b - a).as_micros() as u32;
        Ok(Reaction {
            predicted,
            continuation,
            frame_time: rec.clip.frame_time,
            retrieval: Retrieval {
                clip_id: rec.id,
                clip_name: rec.name.clone(),
                event_id: event.id,
                subset: key,
                score: 1.0,
                fallback: (key != wanted).then_some(wanted),
                runner_ups,
            },
            timings: StageTimings {
                predict_us: us(t0, t1),
                locate_us: us(t1, t2),
                retrieve_us: us(t2, t3),
                blend_us: us(t3, t4),
            },
        })
    }
}

fn current_pose(index: &Index, s: &Session) -> Result<(Pose, MotionType), EngineError> {
    if let Some((id, time)) = s.playhead {
        let rec = index
            .clips
            .iter()
            .find(|c| c.id == id)
            .ok_or_else(|| EngineError::NoData(format!("no clip {id}")))?;
        let f = ((time / rec.clip.frame_time as f64).round() as usize).min(rec.clip.frames() - 1);
        let pose = Pose {
            time,
            root: rec.clip.root_translation[f],
            rotations: rec.clip.frame_rotations(f).to_vec(),
        };
        return Ok((pose, rec.motion));
    }
    let last = s.history.back().cloned().ok_or_else(|| {
        EngineError::InvalidInput("no pose or playhead before the perturbation".into())
    })?;
    Ok((last, MotionType::Walk))
}

fn locate<'a>(
    index: &'a Index,
    topology: &'a str,
    wanted: SubsetKey,
) -> Result<(SubsetKey, &'a crate::engine::index::Subset), EngineError> {
    let dist = |k: &SubsetKey| {
        (k.motion != wanted.motion) as u32 * 8
            + (k.exertion != wanted.exertion) as u32 * 4
            + (k.strength != wanted.strength) as u32 * 2
            + (k.direction != wanted.direction) as u32
    };
    index
        .subsets_of(topology)
        .filter(|(_, s)| !s.events.is_empty())
        .min_by_key(|(k, _)| dist(k))
        .map(|(k, s)| (*k, s))
        .ok_or_else(|| {
            EngineError::NoData(format!("no perturbation events for skeleton {topology}"))
        })
}

/// Yaw (radians about +Y) of a root rotation: where its local +Z points on the ground.
fn yaw_of(q: Quat) -> f32 {
    let f = q * Vec3::Z;
    f.x.atan2(f.z)
}

fn blend(
    cfg: &EngineConfig,
    current: &Pose,
    yaw: f32,
    clip: &crate::mocap::Clip,
    start: usize,
) -> Vec<Pose> {
    let n = ((cfg.continuation_seconds / clip.frame_time) as usize).max(1);
    let end = (start + n).min(clip.frames());
    let r0 = clip.root_translation[start];
    let align = Quat::from_rotation_y(yaw - yaw_of(clip.frame_rotations(start)[0]));
    let offset = current.root - Vec3::new(0.0, r0.y, 0.0) - align * Vec3::new(r0.x, 0.0, r0.z);
    let offset = Vec3::new(offset.x, current.root.y - r0.y, offset.z);
    (start..end)
        .enumerate()
        .map(|(i, f)| {
            let t = i as f32 * clip.frame_time;
            let w = (t / cfg.blend_seconds.max(1e-3)).min(1.0);
            let w = w * w * (3.0 - 2.0 * w);
            let root_clip = align * clip.root_translation[f] + offset;
            let rotations = clip
                .frame_rotations(f)
                .iter()
                .zip(&current.rotations)
                .enumerate()
                .map(|(j, (q, c))| {
                    let target = if j == 0 { align * *q } else { *q };
                    c.slerp(target, w).normalize()
                })
                .collect();
            Pose {
                time: current.time + t as f64,
                root: current.root.lerp(root_clip, w),
                rotations,
            }
        })
        .collect()
}
