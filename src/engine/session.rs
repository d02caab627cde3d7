//! Session state: the client's recent poses (or a playhead on a database clip), from which the
//! current motion, velocities and momenta are computed.

use std::collections::VecDeque;
use std::sync::Arc;

use glam::{Quat, Vec3};

use super::EngineError;
use crate::mocap::{Clip, Skeleton};
use crate::physics::body::BodyModel;

/// One pose of the character: time (s, the client's clock, increasing), root translation (m,
/// world) and local rotations of every joint of the session's skeleton kind.
#[derive(Clone, Debug, PartialEq)]
pub struct Pose {
    pub time: f64,
    pub root: Vec3,
    pub rotations: Vec<Quat>,
}

/// Where the client is in a database clip, when it plays one: the nominal future is known.
#[derive(Clone, Debug, PartialEq)]
pub struct Playhead {
    /// Position of the clip in the index.
    pub clip: usize,
    /// Seconds from the clip's first frame.
    pub time: f32,
    /// Frame time (s) of the replies, the client's own; `None`: the clip's.
    pub frame_time: Option<f32>,
}

/// A client's session: its skeleton kind, body, and recent motion.
#[derive(Clone, Debug)]
pub struct Session {
    pub topology: String,
    /// The session's skeleton: the kind's reference skeleton scaled to the body height.
    pub skeleton: Arc<Skeleton>,
    /// Its roles, solved once ([`super::Rig`]).
    pub rig: Arc<super::Rig>,
    pub body: BodyModel,
    /// Most recent poses, oldest first, at most `history_seconds` old.
    pub history: VecDeque<Pose>,
    pub playhead: Option<Playhead>,
    pub(crate) history_seconds: f64,
    /// Frame time (s) that predictions and continuations are produced at.
    pub frame_time: f32,
    /// The rotations of the last pose the history let go, for the next pose to be decoded into
    /// ([`Session::take_rotation_buffer`]): a steady stream then allocates nothing.
    pub(crate) spare: Vec<Quat>,
}

/// Longest accepted jump between two consecutive poses' times (s); a larger gap restarts the
/// history (the client paused).
const MAX_POSE_GAP: f64 = 0.5;

impl Session {
    /// Adds a pose. Poses must come in time order with finite values and unit quaternions
    /// (within 1e-2), one rotation per joint.
    pub fn push_pose(&mut self, mut pose: Pose) -> Result<(), EngineError> {
        normalize_pose(&mut pose, self.skeleton.len())?;
        if let Some(last) = self.history.back() {
            if pose.time <= last.time {
                return Err(EngineError::InvalidInput(format!(
                    "pose time {} is not after the previous pose's {}",
                    pose.time, last.time
                )));
            }
            if pose.time - last.time > MAX_POSE_GAP {
                self.history.clear();
            }
        }
        self.playhead = None;
        self.history.push_back(pose);
        let newest = self.history.back().map_or(0.0, |p| p.time);
        while self
            .history
            .front()
            .is_some_and(|p| newest - p.time > self.history_seconds)
        {
            if let Some(old) = self.history.pop_front() {
                self.spare = old.rotations;
            }
        }
        Ok(())
    }

    /// An empty buffer for the next pose's rotations: the storage of the last pose the history
    /// let go, so a caller decoding a stream of poses into it allocates nothing.
    pub fn take_rotation_buffer(&mut self) -> Vec<Quat> {
        let mut v = std::mem::take(&mut self.spare);
        v.clear();
        v
    }

    /// Plays a database clip: the history becomes the clip up to `time`, the future is the clip.
    /// Replies come at the clip's frame rate ([`Session::set_playhead_at_rate`] for another).
    pub fn set_playhead(
        &mut self,
        clip: usize,
        time: f32,
        clips: usize,
    ) -> Result<(), EngineError> {
        self.set_playhead_at_rate(clip, time, clips, None)
    }

    /// [`Session::set_playhead`] with the replies at `frame_rate` frames per second (the
    /// client's, within [`REPLY_RATES`]): the clip is resampled at that rate around the
    /// playhead. `None`: the clip's own rate.
    pub fn set_playhead_at_rate(
        &mut self,
        clip: usize,
        time: f32,
        clips: usize,
        frame_rate: Option<f32>,
    ) -> Result<(), EngineError> {
        if let Some(r) = frame_rate
            && !REPLY_RATES.contains(&r)
        {
            return Err(EngineError::InvalidInput(format!(
                "playhead frame rate {r} must be within [{}, {}] frames per second",
                REPLY_RATES.start(),
                REPLY_RATES.end()
            )));
        }
        if clip >= clips {
            return Err(EngineError::NoData(format!("no clip at position {clip}")));
        }
        if !(time.is_finite() && time >= 0.0) {
            return Err(EngineError::InvalidInput(format!(
                "playhead time {time} must be finite and ≥ 0"
            )));
        }
        self.history.clear();
        self.playhead = Some(Playhead {
            clip,
            time,
            frame_time: frame_rate.map(|r| 1.0 / r),
        });
        Ok(())
    }

    /// The current pose: the newest streamed pose.
    pub fn current(&self) -> Option<&Pose> {
        self.history.back()
    }

    /// Frame time (s) of predictions and continuations for streamed poses: the client's own
    /// pose interval (the median over the history, so a late pose does not change it), within
    /// [[`MIN_STREAM_FRAME_TIME`], [`MAX_STREAM_FRAME_TIME`]]; the kind's `frame_time` until two
    /// poses have come. A client streaming at 30 Hz gets 30 frames a second back whatever rate
    /// the database was captured at, and the push costs what that many frames cost.
    pub fn stream_frame_time(&self) -> f32 {
        const N: usize = 64;
        let n = self.history.len().min(N + 1);
        if n < 2 {
            return self.frame_time;
        }
        let mut gaps = [0f64; N];
        let newest = self.history.len() - n;
        for (i, (a, b)) in self
            .history
            .range(newest..)
            .zip(self.history.range(newest + 1..))
            .enumerate()
        {
            gaps[i] = b.time - a.time;
        }
        let gaps = &mut gaps[..n - 1];
        let mid = gaps.len() / 2;
        let (_, median, _) = gaps.select_nth_unstable_by(mid, f64::total_cmp);
        (*median as f32).clamp(MIN_STREAM_FRAME_TIME, MAX_STREAM_FRAME_TIME)
    }
}

/// Shortest frame time (s) replies to streamed poses use: at most 125 frames a second (a
/// 120 Hz stream keeps its rate, clock rounding and all).
pub const MIN_STREAM_FRAME_TIME: f32 = 1.0 / 125.0;
/// Longest frame time (s) replies to streamed poses use: at least 10 frames a second.
pub const MAX_STREAM_FRAME_TIME: f32 = 0.1;
const _: () = assert!(1.0 / *REPLY_RATES.end() == MIN_STREAM_FRAME_TIME);
const _: () = assert!(1.0 / *REPLY_RATES.start() == MAX_STREAM_FRAME_TIME);

/// Frame rates (frames per second) a client may ask its replies at: those of
/// [[`MAX_STREAM_FRAME_TIME`], [`MIN_STREAM_FRAME_TIME`]], 10–125. Written out, not as
/// `1.0 / MIN_STREAM_FRAME_TIME`, which rounds to 124.99999 in `f32` and would refuse 125.
pub const REPLY_RATES: std::ops::RangeInclusive<f32> = 10.0..=125.0;

/// Checks a pose's shape and values, and normalizes its rotations (each norm computed once for
/// both).
fn normalize_pose(pose: &mut Pose, joints: usize) -> Result<(), EngineError> {
    check_frame(pose, joints)?;
    for (j, q) in pose.rotations.iter_mut().enumerate() {
        let n = q.length();
        check_rotation(*q, n, j)?;
        // `Quat::normalize`'s own arithmetic on SSE2 (each component over the norm).
        *q /= n;
    }
    Ok(())
}

/// A rotation of norm `n` is finite and within 1 % of unit.
fn check_rotation(q: glam::Quat, n: f32, j: usize) -> Result<(), EngineError> {
    if !q.is_finite() {
        return Err(EngineError::InvalidInput(format!(
            "rotation of joint {j} is not finite"
        )));
    }
    if (n - 1.0).abs() > 1e-2 {
        return Err(EngineError::InvalidInput(format!(
            "rotation of joint {j} has norm {n:.4}, expected a unit quaternion"
        )));
    }
    Ok(())
}

/// The pose's joint count, time and root.
fn check_frame(pose: &Pose, joints: usize) -> Result<(), EngineError> {
    let bad = |m: String| Err(EngineError::InvalidInput(m));
    if pose.rotations.len() != joints {
        return bad(format!(
            "pose has {} rotations, the skeleton has {joints} joints",
            pose.rotations.len()
        ));
    }
    if !pose.time.is_finite() {
        return bad("pose time is not finite".into());
    }
    if !pose.root.is_finite() || pose.root.abs().max_element() > 1e5 {
        return bad(format!(
            "root translation {:?} is not finite or beyond 100 km",
            pose.root
        ));
    }
    Ok(())
}

/// Interpolation weights this close to a pose take the pose itself (a rotation moves by at most
/// this fraction of the step between the two poses).
const ON_POSE: f32 = 1e-4;

/// Resamples timed poses at a fixed frame time ending at the newest pose, as a clip (slerp
/// between poses). At most `max_frames` frames, in buffers with room for `room` more (the
/// nominal future the engine adds).
pub fn history_clip(
    skel: &Arc<Skeleton>,
    poses: &VecDeque<Pose>,
    frame_time: f32,
    max_frames: usize,
    room: usize,
) -> Option<Clip> {
    let last = poses.back()?;
    let first = poses.front()?;
    let span = last.time - first.time;
    let n = ((span / frame_time as f64).floor() as usize + 1)
        .min(max_frames)
        .max(1);
    let joints = skel.len();
    let mut root_translation = Vec::with_capacity(n + room);
    let mut rotations = Vec::with_capacity((n + room) * joints);
    let mut k = 0usize;
    for i in 0..n {
        let t = last.time - (n - 1 - i) as f64 * frame_time as f64;
        while k + 1 < poses.len() && poses[k + 1].time < t {
            k += 1;
        }
        let a = &poses[k];
        let b = poses.get(k + 1).unwrap_or(a);
        let w = if b.time > a.time {
            ((t - a.time) / (b.time - a.time)).clamp(0.0, 1.0) as f32
        } else {
            0.0
        };
        root_translation.push(a.root.lerp(b.root, w));
        // A stream at the frame time lands on its poses (up to clock rounding): copy them.
        if w <= ON_POSE {
            rotations.extend_from_slice(&a.rotations);
        } else if w >= 1.0 - ON_POSE {
            rotations.extend_from_slice(&b.rotations);
        } else {
            for j in 0..joints {
                rotations.push(a.rotations[j].slerp(b.rotations[j], w));
            }
        }
    }
    Some(Clip {
        skeleton: skel.clone(),
        frame_time,
        root_translation,
        rotations,
        translations: None,
    })
}
