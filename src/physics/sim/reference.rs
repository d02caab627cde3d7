//! What the capture asks of the physical body, per frame of the simulated range: joint targets
//! (local rotations and their rates), the root's trajectory, and the feed-forward wrench that
//! makes the whole-body centre of mass follow the capture.

use glam::{Quat, Vec3};

use crate::mocap::Clip;
use crate::mocap::kinematics::{self, GlobalPoses};
use crate::physics::body::BodyModel;
use crate::physics::momentum;

/// Standard gravity (m/s²), the simulation's.
pub const GRAVITY: f32 = 9.81;
/// Half-width (s) of the moving average that smooths the capture's COM acceleration and
/// angular-momentum rate (second differences of mocap are noisy).
const SMOOTH_HALF_WIDTH: f32 = 0.025;
/// Gap (m) between the capture's lowest point and the ground plane.
const GROUND_MARGIN: f32 = 0.002;

/// Capture-derived targets of the simulated range `[0, frames)`.
pub(crate) struct Reference {
    pub frame_time: f32,
    pub frames: usize,
    pub joints: usize,
    /// Local rotations, `[f * joints + j]`.
    pub local: Vec<Quat>,
    /// Local translations when the clip has them.
    pub translations: Option<Vec<Vec3>>,
    pub poses: GlobalPoses,
    /// Rotation of each simulated joint relative to its body parent (the product of the
    /// captured local rotations along the chain; the local rotation itself for a direct
    /// child), `[f * joints + j]`.
    pub chain_rot: Vec<Quat>,
    /// Position of each simulated joint in its body parent's frame, `[f * joints + j]`.
    pub chain_off: Vec<Vec3>,
    /// Body-frame angular velocity (rad/s) of each chain rotation over `[f, f+1]`.
    pub rel_omega: Vec<Vec3>,
    /// World angular velocity (rad/s) of the root over `[f, f+1]`.
    pub root_omega: Vec<Vec3>,
    /// External force (N) the capture implies on the whole body: m (a_com − g).
    pub force: Vec<Vec3>,
    /// External torque (N·m) about the COM the capture implies: dL/dt.
    pub torque: Vec<Vec3>,
    /// The capture's whole-body COM (m) and COM velocity (m/s) per frame.
    pub com: Vec<Vec3>,
    pub com_vel: Vec<Vec3>,
    /// Where each body's collider starts in the body's frame (m): the joint itself, except for
    /// a foot, whose collider is a sole from under the heel to the ball (see [`soles`]).
    pub sole: Vec<Vec3>,
    /// Height (m) of the ground plane: the lowest capsule bottom of the range, less
    /// [`GROUND_MARGIN`], so the captured motion itself never goes through it.
    pub ground_y: f32,
}

impl Reference {
    /// Targets for frames `[start, end)` of a clip (metres, scaled).
    pub fn new(
        clip: &Clip,
        model: &BodyModel,
        radius: &[f32],
        anchors: &[Option<usize>],
        range: (usize, usize),
        heel: f32,
    ) -> Self {
        let range = clip.slice(range.0, range.1);
        let n = range.joints();
        let frames = range.frames();
        let dt = range.frame_time;
        let poses = kinematics::forward_kinematics(&range);
        let (chain_rot, chain_off) = chains(&range, anchors);
        let mut rel_omega = vec![Vec3::ZERO; n * frames];
        let mut root_omega = vec![Vec3::ZERO; frames];
        for f in 0..frames.saturating_sub(1) {
            for j in 0..n {
                let (a, b) = (chain_rot[f * n + j], chain_rot[(f + 1) * n + j]);
                rel_omega[f * n + j] = body_rate(a, b, dt);
            }
            root_omega[f] = kinematics::angular_velocity(
                poses.orientation(f, 0),
                poses.orientation(f + 1, 0),
                dt,
            );
        }
        if frames >= 2 {
            for j in 0..n {
                rel_omega[(frames - 1) * n + j] = rel_omega[(frames - 2) * n + j];
            }
            root_omega[frames - 1] = root_omega[frames - 2];
        }
        let wb = momentum::whole_body(model, &poses, dt);
        let k = (SMOOTH_HALF_WIDTH / dt).round() as usize;
        let acc = smooth(&wb.com_acceleration, k);
        let dl = smooth(&kinematics::differentiate(&wb.angular_momentum, 1, dt), k);
        let m = model.total_mass;
        let force = acc.iter().map(|a| (*a + Vec3::Y * GRAVITY) * m).collect();
        let sole = soles(&range.skeleton, model, &poses, heel);
        let ground_y = ground_height(model, &poses, radius, &sole);
        Reference {
            frame_time: dt,
            frames,
            joints: n,
            local: range.rotations.clone(),
            translations: range.translations.clone(),
            poses,
            chain_rot,
            chain_off,
            rel_omega,
            root_omega,
            force,
            torque: dl,
            sole,
            com: wb.com,
            com_vel: wb.com_velocity,
            ground_y,
        }
    }

    /// Frame index and blend factor of time `t` (s from the range start).
    pub fn at(&self, t: f32) -> (usize, f32) {
        let x = (t / self.frame_time).clamp(0.0, (self.frames - 1) as f32);
        let f = (x.floor() as usize).min(self.frames.saturating_sub(2));
        (f, (x - f as f32).clamp(0.0, 1.0))
    }

    /// Target of joint `j` relative to its body parent at time `t`: rotation and pivot.
    pub fn chain_at(&self, t: f32, j: usize) -> (Quat, Vec3) {
        let (f, a) = self.at(t);
        let n = self.joints;
        let f1 = (f + 1).min(self.frames - 1);
        (
            self.chain_rot[f * n + j].slerp(self.chain_rot[f1 * n + j], a),
            self.chain_off[f * n + j].lerp(self.chain_off[f1 * n + j], a),
        )
    }

    /// Root position and orientation at time `t`.
    pub fn root_at(&self, t: f32) -> (Vec3, Quat) {
        let (f, a) = self.at(t);
        let f1 = (f + 1).min(self.frames - 1);
        (
            self.poses
                .position(f, 0)
                .lerp(self.poses.position(f1, 0), a),
            self.poses
                .orientation(f, 0)
                .slerp(self.poses.orientation(f1, 0), a),
        )
    }

    /// Linear interpolation of a per-frame series at time `t`.
    pub fn lerp_at(&self, series: &[Vec3], t: f32) -> Vec3 {
        let (f, a) = self.at(t);
        let f1 = (f + 1).min(self.frames - 1);
        series[f].lerp(series[f1], a)
    }

    /// Global linear and angular velocity of every joint at frame `f` (central differences).
    pub fn velocities(&self, f: usize) -> (Vec<Vec3>, Vec<Vec3>) {
        let n = self.joints;
        let (a, b) = (f.saturating_sub(1), (f + 1).min(self.frames - 1));
        let h = (b - a).max(1) as f32 * self.frame_time;
        let lin = (0..n)
            .map(|j| (self.poses.position(b, j) - self.poses.position(a, j)) / h)
            .collect();
        let ang = (0..n)
            .map(|j| {
                kinematics::angular_velocity(
                    self.poses.orientation(a, j),
                    self.poses.orientation(b, j),
                    h,
                )
            })
            .collect();
        (lin, ang)
    }
}

/// Rotation and pivot of every joint relative to its body parent `anchors[j]`, per frame:
/// the captured local transforms composed along the chain of copied joints between them.
fn chains(clip: &Clip, anchors: &[Option<usize>]) -> (Vec<Quat>, Vec<Vec3>) {
    let n = clip.joints();
    let skel = &clip.skeleton;
    let mut rot = vec![Quat::IDENTITY; n * clip.frames()];
    let mut off = vec![Vec3::ZERO; n * clip.frames()];
    for f in 0..clip.frames() {
        for j in 0..n {
            let Some(a) = anchors[j] else { continue };
            let (mut r, mut o) = (clip.rotations[f * n + j], clip.local_translation(f, j));
            let mut k = skel.parents[j];
            while let Some(p) = k.filter(|&p| p != a) {
                let l = clip.rotations[f * n + p];
                r = l * r;
                o = l * o + clip.local_translation(f, p);
                k = skel.parents[p];
            }
            rot[f * n + j] = r;
            off[f * n + j] = o;
        }
    }
    (rot, off)
}

/// Body-frame angular velocity taking local rotation `a` to `b` in `dt`: 2 log(a⁻¹ b) / dt.
fn body_rate(a: Quat, b: Quat, dt: f32) -> Vec3 {
    let mut d = a.conjugate() * b;
    if d.w < 0.0 {
        d = -d;
    }
    let s = Vec3::new(d.x, d.y, d.z);
    let len = s.length();
    if len < 1e-9 {
        return s * (2.0 / dt);
    }
    s / len * (2.0 * len.atan2(d.w) / dt)
}

/// Centred moving average of half-width `k` frames.
fn smooth(v: &[Vec3], k: usize) -> Vec<Vec3> {
    if k == 0 {
        return v.to_vec();
    }
    (0..v.len())
        .map(|i| {
            let (a, b) = (i.saturating_sub(k), (i + k + 1).min(v.len()));
            v[a..b].iter().copied().sum::<Vec3>() / (b - a) as f32
        })
        .collect()
}

/// Lowest point of every segment capsule over the range, less the margin.
fn ground_height(model: &BodyModel, poses: &GlobalPoses, radius: &[f32], sole: &[Vec3]) -> f32 {
    let lows: Vec<f32> = (0..poses.frames())
        .map(|f| {
            (0..poses.joints)
                .filter(|&j| radius[j] > 0.0)
                .map(|j| {
                    let (p, q) = (poses.position(f, j), poses.orientation(f, j));
                    let (a, b) = (p + q * sole[j], p + q * model.segments[j].bone);
                    a.y.min(b.y) - radius[j]
                })
                .fold(f32::INFINITY, f32::min)
        })
        .filter(|y| y.is_finite())
        .collect();
    if lows.is_empty() {
        return 0.0;
    }
    lows.into_iter().fold(f32::INFINITY, f32::min) - GROUND_MARGIN
}

/// Most a heel (m) is put under the ankle.
const MAX_HEEL_DROP: f32 = 0.12;

/// The start of every body's collider in its own frame: zero, except for feet. A capsule
/// from the ankle to the ball of the foot has no heel, so a foot the capture holds flat
/// would stand on its toes and the body would sink once nothing holds it up. A foot's
/// collider starts under the ankle instead, at the ball's height in the frame where the
/// ankle is lowest (the foot flat), so the sole lies flat on the ground where the capture's
/// foot does, and `heel` m further back (a heel behind the ankle: without one, a body whose
/// COM is behind the stance ankle rolls back over the sole's end).
fn soles(
    skel: &crate::mocap::Skeleton,
    model: &BodyModel,
    poses: &GlobalPoses,
    heel: f32,
) -> Vec<Vec3> {
    let roles = crate::mocap::names::roles(skel);
    let mut out = vec![Vec3::ZERO; skel.len()];
    for j in 0..skel.len() {
        if roles[j].0 != crate::mocap::names::Role::Foot || model.segments[j].mass <= 0.0 {
            continue;
        }
        let Some(flat) = (0..poses.frames())
            .min_by(|&a, &b| poses.position(a, j).y.total_cmp(&poses.position(b, j).y))
        else {
            continue;
        };
        let (p, q) = (poses.position(flat, j), poses.orientation(flat, j));
        let ball = p + q * model.segments[j].bone;
        let drop = (p.y - ball.y).clamp(0.0, MAX_HEEL_DROP);
        let ahead = ball - p;
        let back = -Vec3::new(ahead.x, 0.0, ahead.z).normalize_or_zero();
        out[j] = q.conjugate() * (Vec3::NEG_Y * drop + back * heel);
    }
    out
}
