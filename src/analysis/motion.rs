//! Motion type (walk / run / jump) from the range of arm rotation and the root's vertical
//! trajectory, the paper's section VI.B.
//!
//! Features, all free of units and frame rate (lengths over the leg length, angles in degrees,
//! quantiles instead of extremes so one noisy frame does not decide):
//! - arm swing: the upper arm's angle in the sagittal plane of the heading frame (0 = hanging,
//!   positive = forward), range between the 5th and 95th percentile, the larger of both arms;
//! - root rise: how far the root climbs above its own median height (99th percentile minus
//!   median), over the leg length — a jump lifts the whole body, gait only bobs;
//! - root bob: the spread (5th–95th percentile) of the root height after removing its 1 s moving
//!   average, over the leg length — running bounces more than walking.
//!
//! Decision for one window ([`classify_features`]): jump if the rise exceeds [`JUMP_RISE`]; else
//! run if the bob exceeds [`RUN_BOB`]; else walk. The thresholds are midpoints between the class
//! distributions measured on the shared captures (see each constant); no clip is tuned on its own.
//!
//! Arm swing, the paper's first cue, is computed and reported but does not decide: on the shared
//! captures it overlaps between walking and running (CMU walks 26–69°, CMU runs 50–70°; LAFAN1
//! walking windows 15–79°, running windows 30–185°), while the root's vertical bob separates
//! them with a margin (CMU walks ≤ 0.05 leg lengths, runs ≥ 0.10).
//!
//! A whole clip ([`classify`]) is cut into windows of [`WINDOW_S`] (hop [`HOP_S`]); it is a jump
//! if at least [`JUMP_SHARE`] of its windows are, else a run if at least [`RUN_SHARE`] of them
//! are, else a walk: a clip is labelled by the most demanding motion that fills a fair part of
//! it (long takes walk between their runs). A clip shorter than a window is one window, which is
//! also what the engine does with its 1–2 s of pose history.

use glam::Vec3;
use serde::Serialize;

use super::signal::{quantile, smooth};
use crate::labels::MotionType;
use crate::mocap::Clip;
use crate::mocap::kinematics::{self, GlobalPoses, Heading};
use crate::mocap::names::{self, Role, Side};

/// Root rise (over leg length) above which a window is a jump: midpoint between the highest
/// rise of any 2 s running or walking window of the shared captures (0.17, LAFAN1
/// obstacles2_subject2_run) and the lowest rise of a CMU jump clip (0.305, 13_11), rounded.
pub const JUMP_RISE: f32 = 0.24;
/// Root bob (over leg length) above which a non-jump window is a run: midpoint between the
/// CMU walks (≤ 0.049; 07_12 excepted, see the report) and the CMU runs (≥ 0.101), rounded.
/// LAFAN1 walking windows reach 0.09 now and then, which the clip vote absorbs.
pub const RUN_BOB: f32 = 0.075;
/// Window length (s) of the clip vote.
pub const WINDOW_S: f32 = 2.0;
/// Hop (s) between windows of the clip vote.
pub const HOP_S: f32 = 0.5;
/// Share of jump windows that makes a clip a jump: a CMU jump clip (3–4 s, one jump of ~0.5 s
/// flight) has the jump in about half of its windows; a long take with one hop over an
/// obstacle does not become a jump.
pub const JUMP_SHARE: f32 = 0.25;
/// Share of run windows (after jumps) that makes a clip a run: the LAFAN1 walking takes have at
/// most 16 % of their windows over [`RUN_BOB`] (walk2_subject1: 12 of 77), the running takes at
/// least 34 % (obstacles2_subject2_run, which walks for its first 18 s: 20 of 59).
pub const RUN_SHARE: f32 = 0.3;

/// The classifier's inputs for one clip or window.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MotionFeatures {
    /// Range (deg) of the upper-arm swing angle, larger of both arms.
    pub arm_swing_deg: f32,
    /// Root rise above its median height, over the leg length.
    pub root_rise: f32,
    /// Spread of the detrended root height, over the leg length.
    pub root_bob: f32,
    /// Median horizontal root speed in leg lengths per second (reported, not used to decide).
    pub speed: f32,
    /// Leg length (m) the lengths were divided by.
    pub leg_length: f32,
}

/// Leg length (m) of a skeleton: thigh plus shin bone (the offsets of the shin and foot joints),
/// the mean of both sides; `None` when the names do not say which joints those are.
pub fn leg_length(skel: &crate::mocap::Skeleton) -> Option<f32> {
    let side = |s: Side| {
        let shin = names::find(skel, Role::Shin, s)?;
        let foot = names::find(skel, Role::Foot, s)?;
        Some(skel.offsets[shin].length() + skel.offsets[foot].length())
    };
    match (side(Side::Left), side(Side::Right)) {
        (Some(a), Some(b)) => Some(0.5 * (a + b)),
        (a, b) => a.or(b),
    }
    .filter(|l| *l > 0.0)
}

/// Computes the features of a clip (metres). Clips shorter than 3 frames give zeros.
pub fn features(clip: &Clip) -> MotionFeatures {
    let poses = kinematics::forward_kinematics(clip);
    let headings = kinematics::headings(&clip.skeleton, &poses);
    features_from_poses(clip, &poses, &headings)
}

/// [`features`] from poses and headings already computed.
pub fn features_from_poses(
    clip: &Clip,
    poses: &GlobalPoses,
    headings: &[Heading],
) -> MotionFeatures {
    let frames = poses.frames();
    let root_y: Vec<f32> = (0..frames).map(|f| poses.position(f, 0).y).collect();
    let leg = leg_length(&clip.skeleton)
        .unwrap_or_else(|| 0.5 * quantile(&root_y, 0.5).max(1e-3))
        .max(1e-3);
    if frames < 3 {
        return MotionFeatures {
            arm_swing_deg: 0.0,
            root_rise: 0.0,
            root_bob: 0.0,
            speed: 0.0,
            leg_length: leg,
        };
    }
    let dt = clip.frame_time;
    let med = quantile(&root_y, 0.5);
    let root_rise = (quantile(&root_y, 0.99) - med) / leg;
    let as_vec: Vec<Vec3> = root_y.iter().map(|&y| Vec3::Y * y).collect();
    let trend = smooth(&as_vec, dt, 1.0 / 3.0);
    let detrended: Vec<f32> = root_y.iter().zip(&trend).map(|(y, t)| y - t.y).collect();
    let root_bob = (quantile(&detrended, 0.95) - quantile(&detrended, 0.05)) / leg;
    let speeds: Vec<f32> = (1..frames)
        .map(|f| {
            let d = poses.position(f, 0) - poses.position(f - 1, 0);
            Vec3::new(d.x, 0.0, d.z).length() / dt
        })
        .collect();
    let speed = quantile(&speeds, 0.5) / leg;
    MotionFeatures {
        arm_swing_deg: arm_swing(clip, poses, headings),
        root_rise,
        root_bob,
        speed,
        leg_length: leg,
    }
}

/// Range (deg, 5th–95th percentile) of the upper-arm swing angle in the heading frame's
/// sagittal plane, the larger of the two arms (0 when no arm is found).
fn arm_swing(clip: &Clip, poses: &GlobalPoses, headings: &[Heading]) -> f32 {
    let skel = &clip.skeleton;
    let arm = |side: Side| -> Option<f32> {
        let shoulder = names::find(skel, Role::UpperArm, side)?;
        let elbow = names::find(skel, Role::Forearm, side)?;
        let angles: Vec<f32> = (0..poses.frames())
            .map(|f| {
                let d = headings[f]
                    .to_local_dir(poses.position(f, elbow) - poses.position(f, shoulder));
                d.z.atan2(-d.y).to_degrees()
            })
            .collect();
        Some(quantile(&angles, 0.95) - quantile(&angles, 0.05))
    };
    arm(Side::Left)
        .into_iter()
        .chain(arm(Side::Right))
        .fold(0.0, f32::max)
}

/// The motion type a set of features says (see the module documentation).
pub fn classify_features(f: &MotionFeatures) -> MotionType {
    if f.root_rise > JUMP_RISE {
        MotionType::Jump
    } else if f.root_bob > RUN_BOB {
        MotionType::Run
    } else {
        MotionType::Walk
    }
}

/// The motion type of one window of pose history (metres; any frame rate): its features
/// decide directly, with no vote. This is what the engine calls on its recent frames.
pub fn classify_window(window: &Clip) -> MotionType {
    classify_features(&features(window))
}

/// Per-window classification of a clip: (start frame, features, type) for windows of
/// [`WINDOW_S`] every [`HOP_S`]; a clip shorter than a window is one window.
pub fn window_votes(clip: &Clip) -> Vec<(usize, MotionFeatures, MotionType)> {
    let w = ((WINDOW_S / clip.frame_time).round() as usize).max(3);
    let hop = ((HOP_S / clip.frame_time).round() as usize).max(1);
    let starts: Vec<usize> = if clip.frames() <= w {
        vec![0]
    } else {
        (0..=clip.frames() - w).step_by(hop).collect()
    };
    starts
        .into_iter()
        .map(|s| {
            let f = features(&clip.slice(s, s + w));
            (s, f, classify_features(&f))
        })
        .collect()
}

/// The motion type of a whole clip (metres; any frame rate) by the window vote described in
/// the module documentation.
pub fn classify(clip: &Clip) -> MotionType {
    let votes = window_votes(clip);
    let n = votes.len().max(1) as f32;
    let count = |t: MotionType| votes.iter().filter(|v| v.2 == t).count() as f32;
    let jumps = count(MotionType::Jump);
    if jumps / n >= JUMP_SHARE {
        return MotionType::Jump;
    }
    let rest = (n - jumps).max(1.0);
    if count(MotionType::Run) / rest >= RUN_SHARE {
        MotionType::Run
    } else {
        MotionType::Walk
    }
}
