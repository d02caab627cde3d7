//! How much the root spring holds the body: set (physical reactions let go of it entirely)
//! and read back from its motors (what `SimResult::support` records).

use rapier3d::prelude::JointAxis;

use super::SimConfig;
use super::rig::Rig;

/// Scales every gain of the root spring (vertical support too) by `s` in [0, 1]: 0 leaves
/// the body to itself (no stiffness, no damping: the spring exerts nothing).
pub(crate) fn set_support(rig: &mut Rig, s: f32, cfg: &SimConfig) {
    let r = &cfg.root;
    if let Some(joint) = rig.world.impulse_joints.get_mut(rig.root_spring[0], false) {
        let d = &mut joint.data;
        for (axis, k, c) in [
            (JointAxis::LinX, r.lin_stiffness, r.lin_damping),
            (JointAxis::LinY, r.vert_stiffness, r.vert_damping),
            (JointAxis::LinZ, r.lin_stiffness, r.lin_damping),
        ] {
            d.set_motor(axis, 0.0, 0.0, k * s, c * s);
            d.set_motor_max_force(axis, r.max_force * s);
        }
    }
    if let Some(joint) = rig.world.impulse_joints.get_mut(rig.root_spring[1], false) {
        let d = &mut joint.data;
        for axis in [JointAxis::AngX, JointAxis::AngY, JointAxis::AngZ] {
            let target = d.motor(axis).map_or(0.0, |m| m.target_vel);
            d.set_motor(axis, 0.0, target, r.ang_stiffness * s, r.ang_damping * s);
            d.set_motor_max_force(axis, r.max_torque * s);
        }
    }
}

/// The root spring's strength as its motors have it: the largest of its gains relative to
/// the configured ones (0 = it exerts nothing, 1 = full).
pub(crate) fn support_level(rig: &Rig, cfg: &SimConfig) -> f32 {
    let r = &cfg.root;
    let mut level = 0.0f32;
    for (h, axes) in [
        (
            rig.root_spring[0],
            [
                (JointAxis::LinX, r.lin_stiffness),
                (JointAxis::LinY, r.vert_stiffness),
                (JointAxis::LinZ, r.lin_stiffness),
            ],
        ),
        (
            rig.root_spring[1],
            [
                (JointAxis::AngX, r.ang_stiffness),
                (JointAxis::AngY, r.ang_stiffness),
                (JointAxis::AngZ, r.ang_stiffness),
            ],
        ),
    ] {
        let Some(joint) = rig.world.impulse_joints.get(h) else {
            continue;
        };
        for (axis, full) in axes {
            let Some(m) = joint.data.motor(axis) else {
                continue;
            };
            if m.max_force > 0.0 && (m.stiffness > 0.0 || m.damping > 0.0) {
                // A spring with damping only still acts: count it as a trace of support.
                level = level.max((m.stiffness / full.max(1e-6)).max(1e-3));
            }
        }
    }
    level
}
