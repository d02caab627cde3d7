//! Balance without help: what the body does with its own joints once the root spring lets go.
//!
//! Three simple rules on top of tracking the capture (SIMBICON's, Yin et al. 2007, read with
//! the linear inverted pendulum's capture point instead of its d·c_d + v·c_v):
//! - **Hip strategy (trunk):** a stance hip's motor holds the *pelvis* at the captured world
//!   orientation, with the stance thigh as the lever (its target is computed from the thigh's
//!   actual orientation), so the trunk stays upright whatever the stance leg does.
//! - **Ankle strategy:** a stance ankle leans the shin against the capture-point error, which
//!   moves the centre of pressure the way a person sways back from a nudge.
//! - **Foot placement:** the capture point x_cp = x_com + v_com / ω₀ (ω₀ = √(g / z_com)) is
//!   compared with the capture's own, both relative to the support; the swing thigh is turned
//!   in the world so its foot lands that much further along the error (a recovery step). In
//!   flight both legs are swing legs, so a push in the air moves the landing.
//!
//! Every rule is a change of joint *targets*; the PD motors do the rest. Pure code.

use glam::{Quat, Vec3};
use rapier3d::prelude::JointAxis;

use super::reference::{GRAVITY, Reference};
use super::rig::{Rig, pose};
use super::{BalanceConfig, gq, gv};
use crate::mocap::Skeleton;
use crate::mocap::names::{self, Role, Side};

/// One leg's simulated joints (indices into the skeleton).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Leg {
    pub hip: usize,
    pub knee: usize,
    pub ankle: usize,
}

/// The joints the balance rules act on.
#[derive(Clone, Debug)]
pub(crate) struct Legs {
    /// Left, right.
    pub legs: [Leg; 2],
    /// Whether each joint belongs to a leg (hip bone, thigh, shin, foot, toe).
    pub is_leg: Vec<bool>,
    /// The top of the trunk (neck, else the highest spine joint): the trunk tilt is the angle
    /// of pelvis → this joint from the vertical.
    pub trunk_top: usize,
    /// Hip-to-ankle length (m) at the first frame.
    pub leg_length: f32,
}

impl Legs {
    /// Finds both legs; None when the skeleton lacks a thigh, shin or foot on either side or
    /// one of them has no body (then the push is simulated with the root spring throughout).
    pub fn find(skel: &Skeleton, sim: &[bool], rest: &[Vec3]) -> Option<Legs> {
        let leg = |side| {
            let f = |role| names::find(skel, role, side).filter(|&j| sim[j]);
            Some(Leg {
                hip: f(Role::Thigh)?,
                knee: f(Role::Shin)?,
                ankle: f(Role::Foot)?,
            })
        };
        let legs = [leg(Side::Left)?, leg(Side::Right)?];
        let roles = names::roles(skel);
        let is_leg = roles
            .iter()
            .map(|(r, _)| {
                matches!(
                    r,
                    Role::HipJoint | Role::Thigh | Role::Shin | Role::Foot | Role::Toe
                )
            })
            .collect();
        let body = |role| names::find(skel, role, Side::Center).filter(|&j| sim[j]);
        let trunk_top = body(Role::Neck)
            .or_else(|| body(Role::UpperSpine))
            .or_else(|| body(Role::LowerSpine))?;
        let l = legs[0];
        let leg_length =
            (rest[l.hip] - rest[l.knee]).length() + (rest[l.knee] - rest[l.ankle]).length();
        Some(Legs {
            legs,
            is_leg,
            trunk_top,
            leg_length: leg_length.max(0.3),
        })
    }
}

/// The simulated body's state, read once per step.
pub(crate) struct BodyState {
    pub pos: Vec<Vec3>,
    pub rot: Vec<Quat>,
    pub angvel: Vec<Vec3>,
    pub com: Vec3,
    pub com_vel: Vec3,
}

impl BodyState {
    /// Reads every body of the rig (joints without a body keep zeros and identity).
    pub fn read(rig: &Rig) -> BodyState {
        let n = rig.bodies.len();
        let mut s = BodyState {
            pos: vec![Vec3::ZERO; n],
            rot: vec![Quat::IDENTITY; n],
            angvel: vec![Vec3::ZERO; n],
            com: Vec3::ZERO,
            com_vel: Vec3::ZERO,
        };
        let mut m = 0.0;
        for j in 0..n {
            let Some(rb) = rig.bodies[j].and_then(|h| rig.world.bodies.get(h)) else {
                continue;
            };
            s.pos[j] = gv(rb.translation());
            s.rot[j] = gq(*rb.rotation()).normalize();
            s.angvel[j] = gv(rb.angvel());
            s.com += (s.pos[j] + s.rot[j] * rig.local_com[j]) * rig.mass[j];
            s.com_vel += gv(rb.linvel()) * rig.mass[j];
            m += rig.mass[j];
        }
        if m > 0.0 {
            s.com /= m;
            s.com_vel /= m;
        }
        s
    }
}

/// What the balance rules see at one instant.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Feedback {
    /// Capture-point error (m, horizontal): the body's capture point relative to its support,
    /// less the capture's own.
    pub error: Vec3,
    /// Horizontal COM velocity (m/s) relative to the capture's.
    pub dv: Vec3,
    /// Feet on the ground (left, right).
    pub contact: [bool; 2],
}

/// ω₀ = √(g / z) of the linear inverted pendulum for a COM `z` metres over the ground.
pub fn pendulum_omega(z: f32) -> f32 {
    (GRAVITY / z.max(0.2)).sqrt()
}

/// The capture point x_com + v_com / ω₀ on the ground plane (y = 0), m.
pub fn capture_point(com: Vec3, vel: Vec3, omega0: f32) -> Vec3 {
    flat(com + vel / omega0)
}

fn flat(v: Vec3) -> Vec3 {
    Vec3::new(v.x, 0.0, v.z)
}

/// The capture-point error and COM velocity error at time `t`, given which feet touch.
pub(crate) fn feedback(
    s: &BodyState,
    reference: &Reference,
    legs: &Legs,
    t: f32,
    contact: [bool; 2],
) -> Feedback {
    let (f, _) = reference.at(t);
    let (ref_com, ref_vel) = (
        reference.lerp_at(&reference.com, t),
        reference.lerp_at(&reference.com_vel, t),
    );
    let w_sim = pendulum_omega(s.com.y - reference.ground_y);
    let w_ref = pendulum_omega(ref_com.y - reference.ground_y);
    // The support: the feet on the ground, or both feet in the air.
    let any = contact[0] || contact[1];
    let (mut sup_sim, mut sup_ref, mut k) = (Vec3::ZERO, Vec3::ZERO, 0.0);
    for (side, leg) in legs.legs.iter().enumerate() {
        if contact[side] || !any {
            sup_sim += s.pos[leg.ankle];
            sup_ref += reference.poses.position(f, leg.ankle);
            k += 1.0;
        }
    }
    let rel_sim = capture_point(s.com, s.com_vel, w_sim) - flat(sup_sim / k);
    let rel_ref = capture_point(ref_com, ref_vel, w_ref) - flat(sup_ref / k);
    Feedback {
        error: rel_sim - rel_ref,
        dv: flat(s.com_vel - ref_vel),
        contact,
    }
}

/// The rotation that turns a limb hanging down (−Y) so its end moves along horizontal `shift`
/// (m) for a limb of `length` m, at most `max` rad.
pub fn placement_rotation(shift: Vec3, length: f32, max: f32) -> Quat {
    let d = flat(shift);
    let len = d.length();
    if len < 1e-5 {
        return Quat::IDENTITY;
    }
    let angle = (len / length.max(0.1)).atan().min(max);
    Quat::from_axis_angle((d / len).cross(Vec3::Y), angle)
}

/// Overrides the stance and swing legs' motor targets (after the capture's were set), blended
/// with the capture's by `weight` in [0, 1].
pub(crate) fn apply(
    rig: &mut Rig,
    reference: &Reference,
    (legs, cfg): (&Legs, &BalanceConfig),
    s: &BodyState,
    fb: &Feedback,
    (t, weight): (f32, f32),
) {
    if weight <= 0.0 {
        return;
    }
    let (f, _) = reference.at(t);
    let (_, pelvis_ref) = reference.root_at(t);
    let shift = fb.error * cfg.placement_gain;
    let place = placement_rotation(shift, legs.leg_length, cfg.max_swing);
    // Ankle strategy: lean the shin's top against the error (+Y goes toward −error).
    let lean = placement_rotation(fb.error * cfg.ankle_gain, 1.0, cfg.max_ankle);
    for (side, leg) in legs.legs.iter().enumerate() {
        if fb.contact[side] {
            // A stance leg carries the whole body: its motors get at least the stiffness of
            // the body turning about each joint (the capture's gains are set for the limb).
            let (mass, own) = (rig.total_mass, rig.joint_pd.clone());
            let stance = |j: usize| {
                let (k, c) = stance_pd(cfg, s, mass, j);
                (k.max(own[j].0), c.max(own[j].1))
            };
            let parent_des = desired_parent(reference, rig, leg.hip, pelvis_ref, t);
            let target = parent_des.conjugate() * s.rot[leg.hip];
            // The capture's relative rate stays the velocity target: the stance thigh turns
            // under the pelvis as it does in the capture.
            let hip = Override {
                target,
                vel: None,
                pd: Some(stance(leg.hip)),
            };
            set_target(rig, reference, leg.hip, hip, (t, weight));
            let (knee_ref, _) = reference.chain_at(t, leg.knee);
            let knee = Override {
                target: knee_ref,
                vel: None,
                pd: Some(stance(leg.knee)),
            };
            set_target(rig, reference, leg.knee, knee, (t, weight));
            let shin = s.rot[leg.knee];
            let lean_local = shin.conjugate() * lean.conjugate() * shin;
            let (ankle_ref, _) = reference.chain_at(t, leg.ankle);
            // The foot at its captured world orientation (flat where the capture's is),
            // whatever the shin does, blended in by `foot_world`.
            let foot_world = shin.conjugate() * reference.poses.orientation(f, leg.ankle);
            let ankle_ref = ankle_ref.slerp(foot_world, cfg.foot_world);
            let ankle = Override {
                target: lean_local * ankle_ref,
                vel: None,
                pd: Some(stance(leg.ankle)),
            };
            set_target(rig, reference, leg.ankle, ankle, (t, weight));
        } else {
            let thigh_ref = reference.poses.orientation(f, leg.hip);
            let parent = s.rot[parent_body(rig, leg.hip)];
            let target = parent.conjugate() * place * thigh_ref;
            let swing = Override {
                target,
                vel: None,
                pd: None,
            };
            set_target(rig, reference, leg.hip, swing, (t, weight));
        }
    }
}

/// (stiffness N·m/rad, damping N·m·s/rad) of a stance joint: the whole body's inertia about
/// the joint, m |c − p|², at the stance frequency.
fn stance_pd(cfg: &BalanceConfig, s: &BodyState, mass: f32, j: usize) -> (f32, f32) {
    let inertia = mass * (s.com - s.pos[j]).length_squared().max(0.01);
    let w = cfg.stance_omega;
    (w * w * inertia, 2.0 * w * inertia)
}

/// A joint's new motor settings: target rotation relative to the body parent, optionally a
/// relative velocity target (child frame, rad/s) and gains.
struct Override {
    target: Quat,
    vel: Option<Vec3>,
    pd: Option<(f32, f32)>,
}

/// The nearest ancestor of `j` with a body.
fn parent_body(rig: &Rig, j: usize) -> usize {
    rig.body_parent[j].unwrap_or(0)
}

/// The world orientation a hip's body parent should have for the pelvis to be at `pelvis`:
/// the pelvis itself, or the pelvis composed with the captured chain to the parent body.
fn desired_parent(reference: &Reference, rig: &Rig, hip: usize, pelvis: Quat, t: f32) -> Quat {
    let mut chain = Vec::new();
    let mut p = parent_body(rig, hip);
    for _ in 0..rig.bodies.len() {
        if p == 0 {
            break;
        }
        chain.push(p);
        p = parent_body(rig, p);
    }
    chain
        .iter()
        .rev()
        .fold(pelvis, |q, &b| q * reference.chain_at(t, b).0)
}

/// Sets joint `j`'s motor to an override, each part blended from what the capture set by
/// `weight` (rotations slerped, velocities and gains interpolated).
fn set_target(
    rig: &mut Rig,
    reference: &Reference,
    j: usize,
    o: Override,
    (t, weight): (f32, f32),
) {
    let Some(h) = rig.joints[j] else { return };
    let w = weight.min(1.0);
    let (captured, offset) = reference.chain_at(t, j);
    let mut target = o.target.normalize();
    if target.dot(captured) < 0.0 {
        target = -target;
    }
    let Some(joint) = rig.world.impulse_joints.get_mut(h, false) else {
        return;
    };
    let d = &mut joint.data;
    d.set_local_frame1(pose(offset, captured.slerp(target, w)));
    let v = o.vel.map(|v| [v.x, v.y, v.z]);
    for (k, axis) in [JointAxis::AngX, JointAxis::AngY, JointAxis::AngZ]
        .into_iter()
        .enumerate()
    {
        let Some(m) = d.motor(axis).copied() else {
            continue;
        };
        let vel = v.map_or(m.target_vel, |v| m.target_vel + (v[k] - m.target_vel) * w);
        let (ks, cs) = o.pd.map_or((m.stiffness, m.damping), |(ks, cs)| {
            (
                m.stiffness + (ks - m.stiffness) * w,
                m.damping + (cs - m.damping) * w,
            )
        });
        d.set_motor(axis, 0.0, vel, ks, cs);
    }
}

/// Trunk tilt (rad): the angle of pelvis → trunk top from the vertical.
pub(crate) fn trunk_tilt(pelvis: Vec3, top: Vec3) -> f32 {
    let d = (top - pelvis).normalize_or_zero();
    d.y.clamp(-1.0, 1.0).acos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placement_moves_a_hanging_foot_along_the_shift() {
        for shift in [Vec3::X * 0.2, Vec3::Z * -0.3, Vec3::new(0.1, 0.0, 0.1)] {
            let q = placement_rotation(shift, 0.9, 1.0);
            let foot = q * (Vec3::NEG_Y * 0.9);
            let moved = flat(foot);
            assert!(
                moved.normalize().dot(shift.normalize()) > 0.999,
                "{shift} moved the foot to {moved}"
            );
            assert!((moved.length() - 0.9 * (shift.length() / 0.9).atan().sin()).abs() < 1e-4);
        }
        let q = placement_rotation(Vec3::X * 10.0, 0.9, 0.5);
        assert!(
            (q.angle_between(Quat::IDENTITY) - 0.5).abs() < 1e-4,
            "not clamped"
        );
    }

    #[test]
    fn capture_point_leads_the_com_by_v_over_omega() {
        let w = pendulum_omega(0.981);
        assert!((w - 10f32.sqrt()).abs() < 1e-4);
        let cp = capture_point(Vec3::new(0.0, 1.0, 0.0), Vec3::new(0.0, 0.0, 1.0), w);
        assert!((cp - Vec3::new(0.0, 0.0, 1.0 / w)).length() < 1e-5);
    }

    #[test]
    fn trunk_tilt_is_zero_upright_and_quarter_turn_flat() {
        assert!(trunk_tilt(Vec3::ZERO, Vec3::Y).abs() < 1e-6);
        let flat = trunk_tilt(Vec3::ZERO, Vec3::X);
        assert!((flat - std::f32::consts::FRAC_PI_2).abs() < 1e-5);
    }
}
