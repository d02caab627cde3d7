//! Physical reactions from a reduced model of balance. After the push lands, nothing external
//! holds the body: its centre of mass moves as a linear inverted pendulum over the support
//! (gravity and the ground's reaction at the centre of pressure are the only forces), the
//! centre of pressure stays inside the feet (ankle strategy), and when the capture point
//! leaves what the feet can hold, the upcoming footsteps of the capture are moved to catch it
//! (stepping strategy). A body whose capture point runs away from its support falls, pivoting
//! about the stance foot.
//!
//! The model works on the deviation from the capture: δ, the horizontal offset of the
//! reaction's COM from the captured COM, obeys δ̈ = ω₀² (δ − p) with ω₀ = √(g / z_com) and p
//! the centre-of-pressure offset from the capture's own, bounded by the support. Each foot
//! carries an offset from its captured placement: 0 until it lands after the push, then where
//! the stepping rule put it. The capture's rhythm is kept, except for a quick step: when the
//! capture point leaves a lone stance foot, the capture's swing plays faster (its time runs
//! ahead from then on), the body's own velocity and acceleration staying those of the
//! pendulum. The body parts' own response (the trunk and arms giving way) comes from the
//! tracking simulation the model is applied on; the whole body's path and the legs are the
//! model's, the legs reaching the moved feet by two-bone IK.
//!
//! Everything here is in the skeleton's world (metres, Y up), like the rest of the simulator.

use glam::{Quat, Vec2, Vec3};

use super::reference::GRAVITY;
use super::{Footstep, SimResult};
use crate::labels::Outcome;
use crate::mocap::Clip;
use crate::mocap::footlock;
use crate::mocap::kinematics::{self, Heading, HeadingRule};
use crate::mocap::roles;
use crate::physics::body::BodyModel;

/// Settings of the reduced balance model. Lengths are shares of the leg length, so a child
/// and an adult react alike.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PendulumConfig {
    /// How far the centre of pressure can move from the capture's own inside a foot, forward
    /// or backward and sideways (a foot is ~0.3 leg long and ~0.11 leg wide; the capture's own
    /// pressure already travels along it).
    pub cop_forward: f32,
    pub cop_side: f32,
    /// Gain k of the capture-point feedback p = ξ + k (ξ − c): the deviation's capture point
    /// ξ = δ + δ̇/ω₀ is driven toward the support centre c at the rate k ω₀.
    pub cp_gain: f32,
    /// Seconds after the push starts before the ankles respond (a person's reaction time).
    pub reaction_time: f32,
    /// Seconds a swing needs, after the reaction time, to move its landing all the way: a
    /// foot landing sooner moves only that share of what the rule asks (one landing at the
    /// reaction time not at all).
    pub retarget_time: f32,
    /// A landing moves by the capture-point error beyond this share of the pressure box (0:
    /// every error moves the foot; 1: only what the foot cannot hold).
    pub step_dead_zone: f32,
    /// Farthest a foot lands from the body's COM (horizontally), and farthest across the
    /// stance foot (a cross-over step).
    pub max_reach: f32,
    pub max_cross: f32,
    /// A fall starts when the COM is farther than this from every standing foot
    /// (horizontally), or than `fall_margin` beyond the capture's own distance to its feet,
    /// whichever is more.
    pub fall_lean: f32,
    pub fall_margin: f32,
    /// Angle from the vertical (rad) where a fall comes to rest on the ground.
    pub fall_rest: f32,
    /// A landing moved more than this is a recovery step.
    pub step_shift: f32,
    /// More recovery steps than this, or no recovery within the window, is a stumble.
    pub stumble_steps: usize,
    /// A quick step: when the capture point leaves the stance foot, the capture's swing is
    /// played faster so the foot lands within this many seconds, at most `max_rate` times the
    /// capture's speed. Off by default (`max_rate` 1): while the capture runs ahead, the body
    /// keeps its own speed, so it lands a step behind the capture for good. On the sample's
    /// walks a push from behind then ended 8 cm *behind* the capture 1.5 s later, a strength-A
    /// push from the right took a 48 cm "recovery step" (the fast-forwarded foot pulled back
    /// within reach), and both side pushes on `07_01` fell to the same side. Without it the
    /// swing lands when the capture's does, where the stepping rule puts it.
    pub quick_step: f32,
    pub max_rate: f32,
    /// Recovered: the deviation's speed under this (leg lengths per second), its capture point
    /// inside the pressure box, at least `min_free` s after the push ended.
    pub recover_speed: f32,
    pub min_free: f32,
    /// Integration steps per frame.
    pub substeps: usize,
    /// The capture's foot contacts without flicker ([`footlock::debounced`]): a swing shorter
    /// than `min_swing` s is no swing, a contact shorter than `min_stance` s no landing. Each
    /// landing re-aims the foot and ends a quick step, so a heel strike that the contact rule
    /// sees four times in 80 ms moved the foot four times and warped the capture's time
    /// back and forth.
    pub min_swing: f32,
    pub min_stance: f32,
    /// Gaussian smoothing (s) of the capture's COM before its velocity and acceleration are
    /// taken. A quick step subtracts (rate² − 1) times the capture's acceleration from the
    /// deviation's; a heel strike's spike in a 120 Hz capture's second difference, times 8,
    /// kicked the body by tenths of a metre per second within a frame.
    pub derivative_smoothing: f32,
}

impl Default for PendulumConfig {
    fn default() -> Self {
        PendulumConfig {
            cop_forward: 0.07,
            cop_side: 0.04,
            cp_gain: 1.0,
            reaction_time: 0.1,
            retarget_time: 0.15,
            step_dead_zone: 0.5,
            max_reach: 0.6,
            max_cross: 0.12,
            fall_lean: 0.55,
            fall_margin: 0.3,
            fall_rest: 1.45,
            step_shift: 0.06,
            stumble_steps: 2,
            recover_speed: 0.12,
            quick_step: 0.15,
            max_rate: 1.0,
            min_free: 0.3,
            substeps: 8,
            min_swing: footlock::MIN_SWING,
            min_stance: footlock::MIN_STANCE,
            derivative_smoothing: 0.04,
        }
    }
}

/// The horizontal plane of the heading at the push: `side` is the heading frame's +X (the
/// body's left), `fwd` its +Z.
#[derive(Clone, Copy)]
struct Plane {
    side: Vec2,
    fwd: Vec2,
}

impl Plane {
    fn to_heading(self, v: Vec2) -> Vec2 {
        Vec2::new(v.dot(self.side), v.dot(self.fwd))
    }
    fn to_world(self, h: Vec2) -> Vec2 {
        self.side * h.x + self.fwd * h.y
    }
    /// `v` clamped to the box `[lo, hi]` of the heading axes.
    fn clamp_box(self, v: Vec2, lo: Vec2, hi: Vec2) -> Vec2 {
        self.to_world(self.to_heading(v).clamp(lo, hi))
    }
}

fn h3(v: Vec2) -> Vec3 {
    Vec3::new(v.x, 0.0, v.y)
}

fn h2(v: Vec3) -> Vec2 {
    Vec2::new(v.x, v.z)
}

/// The course of the reduced model over the window.
struct Course {
    /// Capture time (frames from the window start, fractional) shown at every frame.
    tau: Vec<f32>,
    /// Deviation of the COM (m) from the capture's at `tau`, per frame.
    delta: Vec<Vec2>,
    /// Offset (m) of each foot from its captured position, per frame.
    feet: Vec<[Vec3; 2]>,
    steps: Vec<Footstep>,
    recovered: Option<usize>,
    /// Frame where the fall starts, the ground pivot, the direction of the fall, and the
    /// deviation's speed along it then.
    fall: Option<(usize, Vec3, Vec2, f32)>,
}

/// Applies the reduced balance model to a tracked reaction `sim` of a push on `base`, whose
/// window starts at base frame `start`. Returns `sim` unchanged when the skeleton has no legs
/// to stand on or there is no push.
pub(super) fn react(
    base: &Clip,
    start: usize,
    body: &BodyModel,
    mut sim: SimResult,
    cfg: &PendulumConfig,
) -> SimResult {
    let skel = &base.skeleton;
    let map = roles::solve(skel);
    let (Some(legs), Some(leg)) = (footlock::legs(&map), map.leg_length(skel)) else {
        return sim;
    };
    let impulse = h2(sim.force_world) * sim.push_duration;
    let frames = sim.clip.frames();
    if frames < 2 || impulse.length() <= 0.0 {
        return sim;
    }
    // The capture from the window on, with a second more where the clip has it: quick steps
    // play the capture's swing faster, so the reaction runs ahead of the window.
    let extra = (1.0 / base.frame_time).ceil() as usize;
    let pf = sim.push_frame_in_window.min(frames - 1);
    let cap = Captured::new(
        &base.slice(start, start + frames + extra),
        body,
        (legs, leg),
        pf,
        cfg,
    );
    if cap.frames() < frames {
        return sim;
    }
    let plane = Plane {
        side: h2(cap.heading[0]).normalize_or_zero(),
        fwd: h2(cap.heading[1]).normalize_or_zero(),
    };
    let com_height = cap.com[..frames]
        .iter()
        .map(|c| c.y - sim.ground_y)
        .sum::<f32>()
        / frames as f32;
    let model = Model {
        cfg,
        leg,
        omega: (GRAVITY / com_height.max(0.2 * leg)).sqrt(),
        plane,
        dt: base.frame_time,
        push: (
            pf as f32 * base.frame_time,
            sim.push_duration.max(1e-4),
            impulse / body.total_mass.max(1.0),
        ),
    };
    let course = model.run(pf, frames, &cap, sim.ground_y);
    let clip = pose(&cap, &sim, &course, body, legs, pf, cfg);
    // The result's COM path, from the new frames.
    let out = kinematics::forward_kinematics(&clip);
    let com: Vec<Vec3> = (0..clip.frames())
        .map(|f| body.com(out.frame_positions(f), out.frame_orientations(f)))
        .collect();
    sim.com_velocity = kinematics::differentiate(&com, 1, clip.frame_time);
    sim.com = com;
    sim.clip = clip;
    sim.support = (0..sim.support.len())
        .map(|f| if f <= pf { 1.0 } else { 0.0 })
        .collect();
    let recovery = course.steps.iter().filter(|s| s.recovery).count();
    sim.outcome = Some(if course.fall.is_some() {
        Outcome::Fall
    } else if recovery > cfg.stumble_steps || course.recovered.is_none() {
        Outcome::Stumble
    } else if recovery > 0 {
        Outcome::Step
    } else {
        Outcome::Sway
    });
    sim.recovered_frame = course.recovered;
    sim.fell_frame = course.fall.map(|f| f.0);
    sim.footsteps = course.steps;
    sim
}

/// What the model reads from the capture, per captured frame from the window's start.
struct Captured {
    planted: Vec<[bool; 2]>,
    ankles: Vec<[Vec3; 2]>,
    com: Vec<Vec3>,
    /// `com` smoothed ([`PendulumConfig::derivative_smoothing`]), for its derivatives.
    com_smooth: Vec<Vec3>,
    root: Vec<Vec3>,
    /// The heading frame's +X (left) and +Z (forward) in the world, at the push.
    heading: [Vec3; 2],
    /// Seconds per frame.
    dt: f32,
}

impl Captured {
    fn new(
        clip: &Clip,
        body: &BodyModel,
        (legs, leg): ([[usize; 3]; 2], f32),
        at: usize,
        cfg: &PendulumConfig,
    ) -> Captured {
        let poses = kinematics::forward_kinematics(clip);
        let n = clip.frames();
        let ankles: Vec<[Vec3; 2]> = (0..n)
            .map(|f| [poses.position(f, legs[0][2]), poses.position(f, legs[1][2])])
            .collect();
        let com: Vec<Vec3> = (0..n)
            .map(|f| body.com(poses.frame_positions(f), poses.frame_orientations(f)))
            .collect();
        let heading = if n > 0 {
            let at = at.min(n - 1);
            let h = Heading::of(
                &HeadingRule::for_skeleton(&clip.skeleton),
                poses.frame_positions(at),
                poses.frame_orientations(at),
            );
            [h.to_world_dir(Vec3::X), h.to_world_dir(Vec3::Z)]
        } else {
            [Vec3::X, Vec3::Z]
        };
        Captured {
            planted: footlock::debounced(
                &footlock::contacts(&ankles, clip.frame_time, leg),
                clip.frame_time,
                cfg.min_swing,
                cfg.min_stance,
            ),
            com_smooth: crate::analysis::signal::smooth(
                &com,
                clip.frame_time,
                cfg.derivative_smoothing,
            ),
            com,
            root: clip.root_translation.clone(),
            ankles,
            heading,
            dt: clip.frame_time,
        }
    }

    fn frames(&self) -> usize {
        self.planted.len()
    }

    /// The frame at capture time `tau` (frames, fractional), and the blend to the next.
    fn at(&self, tau: f32) -> (usize, usize, f32) {
        let last = self.frames().saturating_sub(1);
        let tau = tau.clamp(0.0, last as f32);
        let k = (tau.floor() as usize).min(last);
        (k, (k + 1).min(last), tau - k as f32)
    }

    fn ankle(&self, tau: f32, s: usize) -> Vec3 {
        let (a, b, w) = self.at(tau);
        self.ankles[a][s].lerp(self.ankles[b][s], w)
    }

    fn com_at(&self, tau: f32) -> Vec3 {
        let (a, b, w) = self.at(tau);
        self.com[a].lerp(self.com[b], w)
    }

    fn root_at(&self, tau: f32) -> Vec3 {
        let (a, b, w) = self.at(tau);
        self.root[a].lerp(self.root[b], w)
    }

    fn planted_at(&self, tau: f32) -> [bool; 2] {
        self.planted[self.at(tau).0]
    }

    /// The capture's COM velocity (m/s, at its own speed) at `tau`.
    fn com_velocity(&self, tau: f32) -> Vec3 {
        let (a, b, _) = self.at(tau);
        let (a, b) = if a == b {
            (a.saturating_sub(1), b)
        } else {
            (a, b)
        };
        if a == b {
            return Vec3::ZERO;
        }
        (self.com_smooth[b] - self.com_smooth[a]) / ((b - a) as f32 * self.dt)
    }

    /// The capture's COM acceleration (m/s², at its own speed) at `tau`: a second difference
    /// over ±2 frames (mocap's single-frame second differences are noise).
    fn com_accel(&self, tau: f32) -> Vec3 {
        let k = self.at(tau).0;
        let last = self.frames().saturating_sub(1);
        let (a, b) = (k.saturating_sub(2), (k + 2).min(last));
        if b <= a + 1 {
            return Vec3::ZERO;
        }
        let (ha, hb) = ((k - a) as f32 * self.dt, (b - k) as f32 * self.dt);
        if ha <= 0.0 || hb <= 0.0 {
            return Vec3::ZERO;
        }
        ((self.com_smooth[b] - self.com_smooth[k]) / hb
            - (self.com_smooth[k] - self.com_smooth[a]) / ha)
            / (0.5 * (ha + hb))
    }
}

struct Model<'a> {
    cfg: &'a PendulumConfig,
    leg: f32,
    omega: f32,
    plane: Plane,
    dt: f32,
    /// Push start (s), duration (s) and velocity change J/m (m/s, horizontal).
    push: (f32, f32, Vec2),
}

impl Model<'_> {
    /// The pressure box of one foot (heading axes, relative to the foot's offset).
    fn foot_box(&self) -> Vec2 {
        Vec2::new(self.cfg.cop_side, self.cfg.cop_forward) * self.leg
    }

    /// Whether a foot whose pressure box sits at `centre` can hold the capture point `xi`.
    fn holds(&self, xi: Vec2, centre: Vec2) -> bool {
        self.plane
            .to_heading(xi - centre)
            .abs()
            .cmple(self.foot_box())
            .all()
    }

    /// Where (world, horizontal) a foot of `side` landing now goes. `natural` is where the
    /// walk would put it, whose pressure box sits at the support centre `c`; the foot moves
    /// by the part of the capture point's error (`xi`) the foot cannot hold, at most
    /// `max_reach` from the body's COM `com`, and across the stance foot at `stance` by no
    /// more than `max_cross`.
    fn landing(
        &self,
        side: usize,
        (xi, c): (Vec2, Vec2),
        natural: Vec2,
        com: Vec2,
        stance: Option<Vec2>,
    ) -> Vec2 {
        let half = self.foot_box() * self.cfg.step_dead_zone;
        let e = self.plane.to_heading(xi - c);
        let shift = e - e.clamp(-half, half);
        let p = natural + self.plane.to_world(shift);
        let p = com + (p - com).clamp_length_max(self.cfg.max_reach * self.leg);
        let Some(stance) = stance else { return p };
        // +X is the body's left: a left foot (0) crossing to the right goes to −X.
        let mut rel = self.plane.to_heading(p - stance);
        let cross = self.cfg.max_cross * self.leg;
        if side == 0 {
            rel.x = rel.x.max(-cross);
        } else {
            rel.x = rel.x.min(cross);
        }
        stance + self.plane.to_world(rel)
    }

    /// Runs the model over output frames `[pf, n)`.
    fn run(&self, pf: usize, n: usize, cap: &Captured, ground: f32) -> Course {
        let cfg = self.cfg;
        let (t_push, dur, dv) = self.push;
        let (mut d, mut v) = (Vec2::ZERO, Vec2::ZERO);
        // Offset of each foot from its captured placement (also its pressure box's offset from
        // the capture's pressure while it stands).
        let mut off = [Vec2::ZERO; 2];
        let mut c = Vec2::ZERO;
        // The foot that landed last (it carries the weight in double support).
        let mut last = None::<usize>;
        // A swing: its first frame and the foot's offset from its captured path then.
        let mut lift: [Option<(usize, Vec3)>; 2] = [None, None];
        // Capture time (frames) and how fast it runs: faster during a quick step.
        let (mut tau, mut rate) = (pf as f32, 1.0f32);
        let mut course = Course {
            tau: (0..n).map(|f| f as f32).collect(),
            delta: vec![Vec2::ZERO; n],
            feet: vec![[Vec3::ZERO; 2]; n],
            steps: Vec::new(),
            recovered: None,
            fall: None,
        };
        let fbox = self.foot_box();
        let h = self.dt / cfg.substeps.max(1) as f32;
        let start = cap.planted_at(tau);
        for (s, l) in lift.iter_mut().enumerate() {
            if !start[s] {
                *l = Some((pf, Vec3::ZERO));
            }
        }
        let mut before = start;
        // The deviation's capture point, its velocity taken against the capture at its own
        // speed (while the capture runs faster, the deviation's velocity holds the difference).
        let capture_point = |d: Vec2, v: Vec2, rate: f32, tau: f32| {
            d + (v + (rate - 1.0) * h2(cap.com_velocity(tau))) / self.omega
        };
        for f in pf..n {
            let t = f as f32 * self.dt;
            let now = cap.planted_at(tau);
            let body = h2(cap.com_at(tau)) + d;
            // Lift-offs and landings of the capture since the last frame.
            for s in 0..2 {
                if before[s] && !now[s] {
                    lift[s] = Some((f, h3(off[s])));
                } else if !before[s] && now[s] && f > pf {
                    // Back to the capture's speed: the deviation's velocity takes it back.
                    let quick = rate > 1.0;
                    v += (rate - 1.0) * h2(cap.com_velocity(tau));
                    rate = 1.0;
                    let xi = d + v / self.omega;
                    let since = t - t_push - cfg.reaction_time;
                    let share = (since / cfg.retarget_time.max(1e-3)).clamp(0.0, 1.0);
                    let natural = h2(cap.ankle(tau, s)) + c;
                    let o = 1 - s;
                    let stance =
                        (now[o] && lift[o].is_none()).then(|| h2(cap.ankle(tau, o)) + off[o]);
                    let p = self.landing(s, (xi, c), natural, body, stance);
                    let to = c + (p - natural) * share;
                    if let Some((from, at)) = lift[s].take() {
                        fill_swing(&mut course.feet, s, (from.max(pf), f), at, h3(to));
                    }
                    off[s] = to;
                    let at = cap.ankle(tau, s) + h3(to);
                    self.step(&mut course, (f, s), at, (to - c).length(), quick);
                    last = Some(s);
                } else if now[s] && last.is_none() {
                    last = Some(s);
                }
            }
            before = now;
            let stands = [0, 1].map(|s| now[s] && lift[s].is_none());
            let stance: Vec<usize> = (0..2).filter(|&s| stands[s]).collect();
            if let Some(&s) = last.filter(|s| stands[*s]).as_ref().or(stance.first()) {
                c = off[s];
            }
            // A quick step: on one foot, once the capture point has left what it can hold, the
            // capture's swing plays faster so the foot lands within `quick_step` s.
            let reacted = t >= t_push + cfg.reaction_time;
            if rate == 1.0 && reacted && stance.len() == 1 {
                let (o, s) = (stance[0], 1 - stance[0]);
                let xi = capture_point(d, v, rate, tau);
                // The swing foot cannot land beyond the stance foot's outer side, so an error
                // that way is no reason to hurry it: the stance foot's pressure and the next
                // landing of the stance foot itself take it.
                let mut e = self.plane.to_heading(xi - off[o]);
                let outer = if o == 0 { 1.0 } else { -1.0 };
                if e.x * outer > 0.0 {
                    e.x = 0.0;
                }
                if !e.abs().cmple(fbox).all() && lift[s].is_some() {
                    let k = cap.at(tau).0;
                    if let Some(td) = (k..cap.frames()).find(|&g| cap.planted[g][s]) {
                        let left = (td as f32 - tau) * self.dt;
                        if left > cfg.quick_step {
                            let r = (left / cfg.quick_step).min(cfg.max_rate);
                            // The capture runs faster from here; the body does not: its
                            // velocity stays, so the deviation's takes the difference.
                            v -= (r - rate) * h2(cap.com_velocity(tau));
                            rate = r;
                        }
                    }
                }
            }
            course.tau[f] = tau;
            course.delta[f] = d;
            for s in 0..2 {
                if lift[s].is_none() {
                    course.feet[f][s] = h3(off[s]);
                }
            }
            if f + 1 == n {
                break;
            }
            let tau0 = tau;
            tau += rate;
            // The pressure region: the boxes of the standing feet.
            let region = stance.iter().fold(None::<(Vec2, Vec2)>, |acc, &s| {
                let o = self.plane.to_heading(off[s]);
                let (lo, hi) = (o - fbox, o + fbox);
                Some(acc.map_or((lo, hi), |(a, b)| (a.min(lo), b.max(hi))))
            });
            // While the capture runs `rate` times faster, its COM accelerates rate² times
            // as much; the body only as gravity and its own support make it.
            let warp = (1.0 - rate * rate) * h2(cap.com_accel(tau));
            for k in 0..cfg.substeps.max(1) {
                let t = (f as f32 + k as f32 / cfg.substeps.max(1) as f32) * self.dt;
                let overlap = ((t + h).min(t_push + dur) - t.max(t_push)).max(0.0);
                v += dv * (overlap / dur);
                let a = warp
                    + match region {
                        None => Vec2::ZERO,
                        Some((lo, hi)) => {
                            let xi = capture_point(d, v, rate, tau);
                            let want = if t < t_push + cfg.reaction_time {
                                c
                            } else {
                                xi + (xi - c) * cfg.cp_gain
                            };
                            let p = self.plane.clamp_box(want, lo, hi);
                            (d - p) * (self.omega * self.omega)
                        }
                    };
                v += a * h;
                d += v * h;
            }
            let t_end = (f + 1) as f32 * self.dt;
            // A fall: the COM farther from every standing foot than the body can lean.
            let com = h2(cap.com_at(tau0)) + d;
            let nearest = stance
                .iter()
                .map(|&s| (s, h2(cap.ankle(tau0, s)) + off[s]))
                .min_by(|a, b| (a.1 - com).length().total_cmp(&(b.1 - com).length()));
            // As far as the capture itself leans over its own feet (a run's take-off leaves
            // the COM well ahead of the foot), plus a margin, or `fall_lean`, whichever is more.
            let own = (0..2)
                .filter(|&s| now[s])
                .map(|s| (h2(cap.com_at(tau0)) - h2(cap.ankle(tau0, s))).length())
                .min_by(f32::total_cmp);
            let lean = own
                .map_or(0.0, |o| o + cfg.fall_margin * self.leg)
                .max(cfg.fall_lean * self.leg);
            if let Some((_, foot)) = nearest.filter(|(_, p)| (*p - com).length() > lean) {
                let dir = (com - foot).normalize_or_zero();
                let pivot = Vec3::new(foot.x, ground, foot.y);
                course.fall = Some((f + 1, pivot, dir, v.dot(dir)));
                for g in f + 1..n {
                    course.tau[g] = tau;
                    course.delta[g] = d;
                    course.feet[g] = course.feet[f];
                }
                return course;
            }
            let xi = capture_point(d, v, rate, tau);
            if course.recovered.is_none()
                && t_end >= t_push + dur + cfg.min_free
                && v.length() < cfg.recover_speed * self.leg
                && self.holds(xi, c)
            {
                course.recovered = Some(f + 1);
            }
        }
        // A foot still in the air at the end heads for where it would land now.
        let xi = capture_point(d, v, rate, tau);
        let body = h2(cap.com_at(tau)) + d;
        for (s, l) in lift.iter().enumerate() {
            if let Some((from, at)) = *l {
                let natural = h2(cap.ankle(tau, s)) + c;
                let p = self.landing(s, (xi, c), natural, body, None);
                fill_swing(
                    &mut course.feet,
                    s,
                    (from.max(pf), n),
                    at,
                    h3(p - natural + c),
                );
            }
        }
        course
    }

    /// Records a landing of foot `s` at frame `f`, at `position`, moved `shift` from where the
    /// capture puts it; a quick step is a recovery step wherever it lands.
    fn step(
        &self,
        course: &mut Course,
        (f, s): (usize, usize),
        position: Vec3,
        shift: f32,
        quick: bool,
    ) {
        course.steps.push(Footstep {
            time: f as f32 * self.dt,
            side: s,
            position,
            shift,
            recovery: quick || shift > self.cfg.step_shift * self.leg,
        });
    }
}

/// Moves foot `s` from offset `from` to `to` over frames `[a, b)` (smoothstep).
fn fill_swing(feet: &mut [[Vec3; 2]], s: usize, (a, b): (usize, usize), from: Vec3, to: Vec3) {
    let len = b.saturating_sub(a).max(1) as f32;
    for (i, f) in (a..b.min(feet.len())).enumerate() {
        let x = (i as f32 + 1.0) / len;
        let w = x * x * (3.0 - 2.0 * x);
        feet[f][s] = from.lerp(to, w);
    }
}

/// The reaction's frames: the tracked frames before the push; from it on, the captured root
/// path (at the course's capture time) moved by the deviation, the tracked body parts, the
/// legs reaching the moved feet, and once fallen the body pivoting about its stance foot to
/// the ground.
fn pose(
    cap: &Captured,
    sim: &SimResult,
    course: &Course,
    body: &BodyModel,
    legs: [[usize; 3]; 2],
    pf: usize,
    cfg: &PendulumConfig,
) -> Clip {
    let skel = sim.clip.skeleton.clone();
    let n = sim.clip.frames();
    let j = skel.len();
    let mut out = sim.clip.clone();
    let tracked = kinematics::forward_kinematics(&out);
    // The tracking's own error at the push, faded out over 0.3 s so the reaction starts where
    // the tracked body is.
    let root_err = h2(sim.clip.root_translation[pf] - cap.root[pf]);
    let foot_err = [0, 1].map(|s| tracked.position(pf, legs[s][2]) - cap.ankles[pf][s]);
    let com_err = h2(sim.com[pf] - cap.com[pf]);
    let fade = |f: usize| (1.0 - (f - pf) as f32 * sim.clip.frame_time / 0.3).max(0.0);
    let mut g = vec![Quat::IDENTITY; j];
    let mut pos = vec![Vec3::ZERO; j];
    for f in pf..n {
        let (w, tau) = (fade(f), course.tau[f]);
        // Where the whole-body COM must be: the capture's, moved by the deviation.
        let target = h2(cap.com_at(tau)) + course.delta[f] + com_err * w;
        let root_h = h2(cap.root_at(tau)) + course.delta[f] + root_err * w;
        let root_y = cap.root_at(tau).y + (sim.clip.root_translation[f].y - cap.root[f].y);
        let mut root = Vec3::new(root_h.x, root_y, root_h.y);
        let local = &mut out.rotations[f * j..(f + 1) * j];
        let goals = [0, 1].map(|s| cap.ankle(tau, s) + course.feet[f][s] + foot_err[s] * w);
        // The legs reach the feet; the pelvis then moves so the COM is where the model has it
        // (a planted leg leaning under a moved pelvis carries its mass less far).
        for _ in 0..3 {
            kinematics::global_rotations_into(&skel, local, &mut g);
            // A leg cannot stretch past its length: the pelvis sinks instead.
            let mut drop = 0.0f32;
            for (chain, goal) in legs.iter().zip(goals) {
                let [hip, knee, ankle] = *chain;
                let at = |k| kinematics::joint_position(&skel, root, &g, k);
                let hp = at(hip);
                let reach = 0.995 * ((at(knee) - hp).length() + (at(ankle) - at(knee)).length());
                let dxz = h2(goal - hp).length();
                let dy = hp.y - goal.y;
                if dxz < reach && dxz * dxz + dy * dy > reach * reach {
                    drop = drop.max(dy - (reach * reach - dxz * dxz).sqrt());
                }
            }
            root.y = root_y - drop;
            for (chain, goal) in legs.iter().zip(goals) {
                footlock::two_bone(&skel, root, local, *chain, goal);
            }
            kinematics::pose_into(&skel, root, local, None, &mut pos, &mut g);
            let miss = target - h2(body.com(&pos, &g));
            if miss.length() < 1e-4 {
                break;
            }
            root += h3(miss);
        }
        out.root_translation[f] = root;
    }
    if let Some((f0, pivot, dir, speed)) = course.fall
        && f0 < n
    {
        fall(&mut out, (f0, pivot, dir, speed), sim.ground_y, cfg);
    }
    out
}

/// From frame `f0` on, the body frozen in its pose at `f0` tips over about `pivot` (on the
/// ground) in the horizontal direction `dir`, as a rigid inverted pendulum starting with the
/// deviation's `speed` along it, until it lies at `fall_rest` from the vertical.
fn fall(
    out: &mut Clip,
    (f0, pivot, dir, speed): (usize, Vec3, Vec2, f32),
    ground: f32,
    cfg: &PendulumConfig,
) {
    let skel = out.skeleton.clone();
    let j = skel.len();
    let n = out.frames();
    let root0 = out.root_translation[f0];
    let local0: Vec<Quat> = out.rotations[f0 * j..(f0 + 1) * j].to_vec();
    let (pos0, _) = kinematics::global_pose(&skel, root0, &local0);
    let top = pos0
        .iter()
        .fold(pivot, |a, p| if p.y > a.y { *p } else { a });
    let arm = top - pivot;
    let l = arm.length().max(0.3);
    let axis = Vec3::Y.cross(h3(dir)).normalize_or_zero();
    if axis == Vec3::ZERO {
        return;
    }
    let theta0 = h2(arm).dot(dir).atan2(arm.y.max(1e-3));
    let (mut theta, mut rate) = (theta0, speed / l);
    let h = out.frame_time / 8.0;
    for f in f0..n {
        if f > f0 {
            for _ in 0..8 {
                if theta >= cfg.fall_rest {
                    rate = 0.0;
                    break;
                }
                rate += GRAVITY / l * theta.sin() * h;
                theta = (theta + rate * h).min(cfg.fall_rest);
            }
        }
        let r = Quat::from_axis_angle(axis, theta - theta0);
        let mut root = pivot + r * (root0 - pivot);
        let mut local = local0.clone();
        local[0] = (r * local0[0]).normalize();
        let (pos, _) = kinematics::global_pose(&skel, root, &local);
        let low = pos.iter().map(|p| p.y).fold(f32::MAX, f32::min);
        if low < ground {
            root.y += ground - low;
        }
        out.root_translation[f] = root;
        out.rotations[f * j..(f + 1) * j].copy_from_slice(&local);
    }
}
