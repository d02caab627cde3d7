//! Carrying the body on its own legs: a virtual force on the whole-body centre of mass made
//! of *internal* joint torques along the stance legs (Jacobian transpose, Pratt et al. 2001's
//! virtual model control, as Coros et al. 2010 use it for gravity compensation and speed
//! control).
//!
//! While the root spring holds the body, its feed-forward force m (a_com − g) carries the
//! weight and drives the captured COM acceleration, so the legs only track the capture as
//! unloaded limbs. Once it lets go, the stance legs must produce that force themselves: a
//! stance chain foot → shin → thigh → pelvis pushing the COM at `x` with force `F` needs, at
//! every joint pivot `p` of the chain, the torque `(x − p) × F` on the body nearer the pelvis
//! and its opposite on the body nearer the ground. The torques are equal and opposite pairs,
//! so they add no momentum: only the ground (through the foot's contact, within friction and
//! under the foot's sole) can turn them into a force on the body.
//!
//! The force is m (a_com − g) of the capture plus a damper on the COM velocity relative to
//! the capture's (it fades a push out as a person's stance leg does, within what the foot
//! supports). Pure code.

use glam::Vec3;

use super::balance::{BodyState, Legs};
use super::reference::Reference;
use super::rig::Rig;
use super::{BalanceConfig, rv};

/// Clears the forces and torques added to every body but the root (whose wrench the
/// feed-forward resets itself): user forces persist in rapier until reset.
pub(crate) fn reset(rig: &mut Rig) {
    for h in rig.bodies.iter().skip(1).flatten() {
        if let Some(rb) = rig.world.bodies.get_mut(*h) {
            rb.reset_forces(false);
            rb.reset_torques(false);
        }
    }
}

/// The share (0–1, left and right) of the body each foot carries: all of it on the only foot
/// down; in double support, more on the foot nearer the COM (horizontally).
pub(crate) fn load_shares(s: &BodyState, legs: &Legs, contact: [bool; 2]) -> [f32; 2] {
    match contact {
        [true, false] => [1.0, 0.0],
        [false, true] => [0.0, 1.0],
        [false, false] => [0.0, 0.0],
        [true, true] => {
            let d = legs.legs.map(|l| {
                let v = s.pos[l.ankle] - s.com;
                Vec3::new(v.x, 0.0, v.z).length()
            });
            let sum = (d[0] + d[1]).max(1e-3);
            [d[1] / sum, d[0] / sum]
        }
    }
}

/// The virtual force (N) on the COM at time `t`: the capture's m (a_com − g) plus
/// `cfg.com_damping` (N·s/m per kg) times the horizontal COM velocity error.
pub(crate) fn virtual_force(
    rig: &Rig,
    reference: &Reference,
    s: &BodyState,
    cfg: &BalanceConfig,
    t: f32,
) -> Vec3 {
    let f = reference.lerp_at(&reference.force, t);
    let dv = reference.lerp_at(&reference.com_vel, t) - s.com_vel;
    f + Vec3::new(dv.x, 0.0, dv.z) * (cfg.com_damping * rig.total_mass)
}

/// Adds the joint torques that make the stance legs push the COM with `force` (N), each leg
/// its share. Every torque is clamped to its joint's strength.
pub(crate) fn apply(rig: &mut Rig, legs: &Legs, s: &BodyState, force: Vec3, shares: [f32; 2]) {
    for (leg, share) in legs.legs.iter().zip(shares) {
        if share <= 0.0 {
            continue;
        }
        let f = force * share;
        let mut b = leg.ankle;
        for _ in 0..rig.bodies.len() {
            let Some(p) = rig.body_parent[b] else { break };
            let tau = (s.com - s.pos[b])
                .cross(f)
                .clamp_length_max(rig.max_torque[b]);
            add_torque(rig, p, tau);
            add_torque(rig, b, -tau);
            if p == 0 {
                break;
            }
            b = p;
        }
    }
}

fn add_torque(rig: &mut Rig, j: usize, tau: Vec3) {
    if let Some(rb) = rig.bodies[j].and_then(|h| rig.world.bodies.get_mut(h)) {
        rb.add_torque(rv(tau), true);
    }
}
