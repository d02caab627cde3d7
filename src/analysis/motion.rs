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
//! - Froude number of the horizontal speed, v²/(g·l): the gait-change speed of bodies of any
//!   size (a child's 1.1 m/s is an adult's 1.6 m/s);
//! - ballistic flight phases ([`super::gait::contacts`]): frames with no foot within 6 % of the
//!   leg length of the window's floor, counted only when the pelvis falls freely through them
//!   (vertical acceleration below −g/2): stepping onto a raised surface lifts both feet above
//!   the window's floor too, but the body is held up (CMU 131_01, 131_02).
//!
//! Decision for one window ([`classify_features`]), built to work on 1 s, which sees one or two
//! steps: jump if the rise exceeds [`JUMP_RISE`], or a flight lasts [`JUMP_FLIGHT_S`], or the
//! body flies at all while in place ([`IN_PLACE_SPEED`]: hopping, rope skipping) or slower than
//! anyone runs ([`HOP_FROUDE`]: a hop out of a walk, CMU 131_03); else run if it
//! flies at all ([`MIN_FLIGHT_S`]: walking never does) or its Froude number reaches
//! [`RUN_FROUDE`]; else walk. Every length is over the leg length of the solved roles. Every
//! threshold but [`JUMP_RISE`] is a physical constant (see each), not fitted to the shared
//! captures, so evaluating on them is leave-one-clip-out by construction; [`JUMP_RISE`] was
//! placed between CMU and LAFAN1 class distributions, and tests/analysis_online.rs shows the
//! windows do not depend on it (each constant scaled by ±15 %, and the rise rule dropped).
//!
//! Arm swing, the paper's first cue, is computed and reported but does not decide: on the shared
//! captures it overlaps between walking and running (CMU walks 26–69°, CMU runs 50–70°; LAFAN1
//! walking windows 15–79°, running windows 30–185°). The root bob (reported) no longer decides
//! either: over 1 s windows fast walks and step-ups bob as much as jogs (walk windows reach
//! 0.16 leg lengths at the 95th percentile, jogs start at 0.05).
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
use crate::mocap::roles::RoleMap;

/// Root rise (over leg length) above which a window is a jump: midpoint between the highest
/// rise of any 2 s running or walking window of the shared captures (0.17, LAFAN1
/// obstacles2_subject2_run) and the lowest rise of a CMU jump clip (0.305, 13_11), rounded.
pub const JUMP_RISE: f32 = 0.24;
/// Froude number at and above which locomotion is a run: people change from walking to running
/// at Fr ≈ 0.5 (Alexander's dynamic similarity; walking is an inverted pendulum, which the
/// ground can no longer hold down above Fr = 1, and people switch well before).
pub const RUN_FROUDE: f32 = 0.5;
/// Shortest ballistic flight phase (s) that makes a window a run (or a jump in place): 2 frames
/// at 30 Hz. Walking never has one; a jog's flight lasts 0.05–0.15 s.
pub const MIN_FLIGHT_S: f32 = 0.05;
/// Ballistic flight (s) at and above which a window is a jump: a flight of T s lifts the centre
/// of mass by g·T²/8, 11 cm at 0.3 s, which running does not reach (its flights are ≤ 0.2 s,
/// 5 cm); a vertical or long jump flies 0.3–0.7 s.
pub const JUMP_FLIGHT_S: f32 = 0.3;
/// Below this speed (leg lengths per second) a body is in place (a walk's slowest windows are
/// ~0.6; standing, hopping and skipping rope stay under 0.3).
pub const IN_PLACE_SPEED: f32 = 0.5;
/// Froude number below which a body that flies is hopping or jumping, not running: people do
/// not run slower than a slow jog, Fr ≈ 0.15–0.2 (1.2–1.3 m/s on a 0.9 m leg), and at walking
/// pace (Fr ≈ 0.1, 0.9 m/s) a ballistic flight is a hop.
pub const HOP_FROUDE: f32 = 0.1;
/// A foot is down when its lowest point is within this share of the leg length of its floor
/// (~5 cm on an adult, ~3 cm on a child).
pub const CONTACT_SHARE: f32 = 0.06;
/// Window length (s) of the clip vote.
pub const WINDOW_S: f32 = 2.0;
/// Hop (s) between windows of the clip vote.
pub const HOP_S: f32 = 0.5;
/// Share of jump windows that makes a clip a jump: a CMU jump clip (3–4 s, one jump of ~0.5 s
/// flight) has the jump in about half of its windows; a long take with one hop over an
/// obstacle does not become a jump.
pub const JUMP_SHARE: f32 = 0.25;
/// Share of run windows (after jumps) that makes a clip a run: the LAFAN1 walking takes have at
/// most 16 % of their windows classified run (walk2_subject1: 12 of 77, with the former bob rule), the running takes at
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
    /// Median horizontal root speed in leg lengths per second.
    pub speed: f32,
    /// Froude number v²/(g·l) of that speed (l the leg length): the dimensionless speed at
    /// which bodies of any size change gait.
    pub froude: f32,
    /// Share of frames with no foot on the ground (see [`flight_share`]).
    pub flight: f32,
    /// Share of frames with both feet down (see [`double_support_share`]).
    pub double_support: f32,
    /// Longest flight phase (s): consecutive frames with no foot down, floor per window
    /// ([`super::gait::contacts`]).
    pub longest_flight_s: f32,
    /// Number of ballistic flight phases in the window.
    pub flights: usize,
    /// Pelvis vertical acceleration (m/s²) over the longest ballistic flight.
    pub flight_accel: f32,
    /// Leg length (m) the lengths were divided by.
    pub leg_length: f32,
}

impl MotionFeatures {
    /// Features of a window too short to measure: every figure zero.
    pub fn zeros(leg_length: f32) -> Self {
        Self {
            arm_swing_deg: 0.0,
            root_rise: 0.0,
            root_bob: 0.0,
            speed: 0.0,
            froude: 0.0,
            flight: 0.0,
            double_support: 0.0,
            longest_flight_s: 0.0,
            flights: 0,
            flight_accel: 0.0,
            leg_length,
        }
    }
}

/// Leg length (m) of a skeleton from its solved roles ([`crate::mocap::roles::leg_length`]).
pub fn leg_length(skel: &crate::mocap::Skeleton) -> Option<f32> {
    crate::mocap::roles::leg_length(skel)
}

/// Lowest point (m, world Y) of each foot per frame: the foot and toe joints of the solved
/// roles and their End Sites. `[left, right]`, empty for a foot the roles do not find.
pub fn foot_heights(clip: &Clip, poses: &GlobalPoses) -> [Vec<f32>; 2] {
    foot_heights_with(clip, poses, &names::roles(&clip.skeleton))
}

/// [`foot_heights`] with the skeleton's roles already solved.
fn foot_heights_with(clip: &Clip, poses: &GlobalPoses, roles: &[(Role, Side)]) -> [Vec<f32>; 2] {
    let skel = &clip.skeleton;
    let side = |s: Side| -> Vec<f32> {
        let joints: Vec<usize> = (0..skel.len())
            .filter(|&j| roles[j].1 == s && matches!(roles[j].0, Role::Foot | Role::Toe))
            .collect();
        if joints.is_empty() {
            return Vec::new();
        }
        (0..poses.frames())
            .map(|f| {
                joints
                    .iter()
                    .flat_map(|&j| {
                        let p = poses.position(f, j);
                        let q = poses.orientation(f, j);
                        std::iter::once(p.y).chain(
                            skel.end_sites
                                .iter()
                                .filter(move |(k, _)| *k == j)
                                .map(move |(_, o)| (p + q * *o).y),
                        )
                    })
                    .fold(f32::MAX, f32::min)
            })
            .collect()
    };
    [side(Side::Left), side(Side::Right)]
}

/// Share of frames with no foot on the ground: both feet's lowest points more than
/// `threshold` (m) above the floor (the 2nd percentile of both feet's lowest points).
pub fn flight_share(feet: &[Vec<f32>; 2], threshold: f32) -> f32 {
    let (l, r) = (&feet[0], &feet[1]);
    if l.is_empty() || r.is_empty() || l.len() != r.len() {
        return 0.0;
    }
    let both: Vec<f32> = l.iter().zip(r).map(|(a, b)| a.min(*b)).collect();
    let floor = quantile(&both, 0.02);
    let flying = both.iter().filter(|&&h| h > floor + threshold).count();
    flying as f32 / both.len() as f32
}

/// Share of frames with both feet on the ground (each foot's lowest point within `threshold`
/// m of that foot's own floor, its 5th percentile): walking has double support every step,
/// running and flight none.
pub fn double_support_share(feet: &[Vec<f32>; 2], threshold: f32) -> f32 {
    let (l, r) = (&feet[0], &feet[1]);
    if l.is_empty() || r.is_empty() || l.len() != r.len() {
        return 0.0;
    }
    let (fl, fr) = (quantile(l, 0.05), quantile(r, 0.05));
    let both = l
        .iter()
        .zip(r)
        .filter(|(a, b)| **a < fl + threshold && **b < fr + threshold)
        .count();
    both as f32 / l.len() as f32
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
    // The pelvis, not joint 0: a placeholder root may sit on the ground.
    let map = crate::mocap::roles::solve(&clip.skeleton);
    let pelvis = map.pelvis;
    let root_y: Vec<f32> = (0..frames).map(|f| poses.position(f, pelvis).y).collect();
    let leg = map
        .leg_length(&clip.skeleton)
        .unwrap_or_else(|| 0.5 * quantile(&root_y, 0.5).max(1e-3))
        .max(1e-3);
    if frames < 3 {
        return MotionFeatures::zeros(leg);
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
            let d = poses.position(f, pelvis) - poses.position(f - 1, pelvis);
            Vec3::new(d.x, 0.0, d.z).length() / dt
        })
        .collect();
    let speed = quantile(&speeds, 0.5) / leg;
    let feet = foot_heights_with(clip, poses, &map.roles);
    let contacts = super::gait::contacts(&feet, &root_y, dt, leg);
    MotionFeatures {
        arm_swing_deg: arm_swing(&map, poses, headings),
        root_rise,
        root_bob,
        speed,
        froude: speed * speed * leg / super::support::G,
        flight: flight_share(&feet, CONTACT_SHARE * leg),
        double_support: double_support_share(&feet, CONTACT_SHARE * leg),
        longest_flight_s: contacts.longest_flight_s,
        flights: contacts.flights,
        flight_accel: contacts.flight_accel,
        leg_length: leg,
    }
}

/// Range (deg, 5th–95th percentile) of the upper-arm swing angle in the heading frame's
/// sagittal plane, the larger of the two arms (0 when no arm is found).
fn arm_swing(map: &RoleMap, poses: &GlobalPoses, headings: &[Heading]) -> f32 {
    let arm = |side: Side| -> Option<f32> {
        let shoulder = map.find(Role::UpperArm, side)?;
        let elbow = map.find(Role::Forearm, side)?;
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

/// The decision thresholds of [`classify_features_with`]; [`Thresholds::default`] holds the
/// physical constants of this module. Scaling them shows how close the captures sit to them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Thresholds {
    /// [`JUMP_RISE`] (leg lengths).
    pub jump_rise: f32,
    /// [`JUMP_FLIGHT_S`] (s).
    pub jump_flight_s: f32,
    /// [`MIN_FLIGHT_S`] (s).
    pub min_flight_s: f32,
    /// [`IN_PLACE_SPEED`] (leg lengths per second).
    pub in_place_speed: f32,
    /// [`RUN_FROUDE`].
    pub run_froude: f32,
    /// [`HOP_FROUDE`].
    pub hop_froude: f32,
}

impl Default for Thresholds {
    fn default() -> Self {
        Self {
            jump_rise: JUMP_RISE,
            jump_flight_s: JUMP_FLIGHT_S,
            min_flight_s: MIN_FLIGHT_S,
            in_place_speed: IN_PLACE_SPEED,
            run_froude: RUN_FROUDE,
            hop_froude: HOP_FROUDE,
        }
    }
}

/// The motion type a set of features says (see the module documentation).
pub fn classify_features(f: &MotionFeatures) -> MotionType {
    classify_features_with(f, &Thresholds::default())
}

/// [`classify_features`] with other thresholds.
pub fn classify_features_with(f: &MotionFeatures, t: &Thresholds) -> MotionType {
    let flies = f.longest_flight_s >= t.min_flight_s;
    let in_place = f.speed < t.in_place_speed || f.froude < t.hop_froude;
    if f.root_rise > t.jump_rise || f.longest_flight_s >= t.jump_flight_s || (flies && in_place) {
        MotionType::Jump
    } else if flies || f.froude >= t.run_froude {
        MotionType::Run
    } else {
        MotionType::Walk
    }
}

/// The motion type of one window of pose history (metres; any frame rate): its features
/// ([`super::window::window_features`], the cheap path) decide directly, with no vote. This is
/// what the engine calls on its recent frames.
pub fn classify_window(window: &Clip) -> MotionType {
    classify_features(&super::window::window_features(window))
}

/// [`classify_window`] of frames `frames` of `clip`, read in place.
pub fn classify_frames(clip: &Clip, frames: std::ops::Range<usize>) -> MotionType {
    classify_features(&super::window::window_features_in(clip, frames))
}

/// [`classify_frames`] with the skeleton's [`super::window::WindowBody`] already solved.
pub fn classify_frames_with(
    body: &super::window::WindowBody,
    clip: &Clip,
    frames: std::ops::Range<usize>,
) -> MotionType {
    classify_features(&super::window::window_features_with(body, clip, frames))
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

/// What a stretch of a labelled clip really shows, seen with more context than a streamed
/// window has: the reference that online classification is scored against
/// (tests/analysis_online.rs and `recoil eval`). A window of a walk clip is a walk; of a run
/// clip, a run if it holds a flight phase or its Froude number (median pelvis speed) reaches
/// [`RUN_FROUDE`], else a walk (long takes walk between their runs); of a jump clip, a jump if
/// it holds a flight phase, else a walk (standing, stepping, crouching before the take-off).
/// A flight phase is at least [`MIN_FLIGHT_S`] of frames with both feet's lowest points more
/// than [`CONTACT_SHARE`] of the leg length above the floor, the floor being the 5th
/// percentile of the lower foot over the centred 3 s of the clip.
#[derive(Clone, Debug)]
pub struct WindowTruth {
    flight: Vec<bool>,
    /// Pelvis horizontal speed over the leg length (1/s), per frame.
    speed: Vec<f32>,
    leg: f32,
    frame_time: f32,
}

impl WindowTruth {
    /// Per-frame flight and speed of a whole clip (metres, Y up; any frame rate).
    pub fn of(clip: &Clip) -> WindowTruth {
        let poses = kinematics::forward_kinematics(clip);
        let feet = foot_heights(clip, &poses);
        let leg = leg_length(&clip.skeleton).unwrap_or(0.9);
        let n = clip.frames();
        let dt = clip.frame_time;
        let lower: Vec<f32> = (0..n)
            .map(|f| {
                let l = feet[0].get(f).copied().unwrap_or(f32::MAX);
                l.min(feet[1].get(f).copied().unwrap_or(f32::MAX))
            })
            .collect();
        let half = (1.5 / dt).round() as usize;
        let stride = ((0.1 / dt).round() as usize).max(1);
        let mut floor = vec![0.0; n];
        for s in (0..n).step_by(stride) {
            let c = (s + stride / 2).min(n - 1);
            let seg = &lower[c.saturating_sub(half)..(c + half + 1).min(n)];
            let fl = quantile(seg, 0.05);
            floor[s..(s + stride).min(n)].fill(fl);
        }
        let up: Vec<bool> = (0..n)
            .map(|f| lower[f] < f32::MAX && lower[f] > floor[f] + CONTACT_SHARE * leg)
            .collect();
        let min_run = (MIN_FLIGHT_S / dt).round().max(1.0) as usize;
        let mut flight = vec![false; n];
        let mut f = 0;
        while f < n {
            let e = (f..n).find(|&k| !up[k]).unwrap_or(n);
            if e - f >= min_run {
                flight[f..e].fill(true);
            }
            f = e.max(f + 1);
        }
        let pelvis = crate::mocap::roles::solve(&clip.skeleton).pelvis;
        let speed: Vec<f32> = (0..n)
            .map(|f| {
                let (a, b) = (f.saturating_sub(1), (f + 1).min(n - 1));
                let d = poses.position(b, pelvis) - poses.position(a, pelvis);
                glam::Vec2::new(d.x, d.z).length() / (dt * (b - a).max(1) as f32) / leg
            })
            .collect();
        WindowTruth {
            flight,
            speed,
            leg,
            frame_time: dt,
        }
    }

    /// The motion over the `seconds` up to and including `frame` ([`WindowTruth::motion`]).
    pub fn before(&self, label: MotionType, frame: usize, seconds: f32) -> MotionType {
        let back = (seconds / self.frame_time).round() as usize;
        self.motion(label, frame.saturating_sub(back), frame + 1)
    }

    /// The motion of frames `a..b` of the clip, which is labelled `label` as a whole.
    pub fn motion(&self, label: MotionType, a: usize, b: usize) -> MotionType {
        let b = b.min(self.flight.len());
        let a = a.min(b);
        if a == b {
            return label;
        }
        let flies = self.flight[a..b].iter().any(|&x| x);
        let v = quantile(&self.speed[a..b], 0.5);
        let froude = v * v * self.leg / super::support::G;
        match label {
            MotionType::Walk => MotionType::Walk,
            MotionType::Run if flies || froude >= RUN_FROUDE => MotionType::Run,
            MotionType::Jump if flies => MotionType::Jump,
            _ => MotionType::Walk,
        }
    }
}
