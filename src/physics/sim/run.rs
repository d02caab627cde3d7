//! The simulation loop: set motor targets from the capture, apply the feed-forward wrench and
//! the push, step, record every frame.

use glam::{Quat, Vec3};

use super::control::Control;
use super::record::Recorder;
use super::reference::Reference;
use super::rig::{self, InitialState, Rig, pose};
use super::{PushSpec, SimConfig, SimError, SimResult, gq, gv, rv};
use crate::mocap::Clip;
use crate::mocap::kinematics::{Heading, HeadingRule};
use crate::physics::body::BodyModel;

/// The push as the loop applies it.
struct ActivePush {
    /// Seconds from the window start.
    start: f32,
    end: f32,
    joint: usize,
    force: Vec3,
}

/// What the loop needs besides the rig.
struct Window<'a> {
    reference: &'a Reference,
    push: ActivePush,
    cfg: &'a SimConfig,
    /// The balance controller of a physical reaction (None: assisted throughout).
    control: Option<Control>,
}

/// Simulates frames `[start, end)` of a clip with one push, and records them.
pub(super) fn simulate_window(
    clip: &Clip,
    body: &BodyModel,
    (start, end): (usize, usize),
    push: &PushSpec,
    joint: usize,
    cfg: &SimConfig,
) -> Result<SimResult, SimError> {
    let skel = &clip.skeleton;
    let sim = rig::simulated_joints(skel, body);
    let (reference, mut rig) = prepare(clip, body, &sim, (start, end), cfg);
    // The push, in the world: heading of the captured pose at the push frame.
    let pf = push.frame - start;
    let heading = Heading::of(
        &HeadingRule::for_skeleton(skel),
        reference.poses.frame_positions(pf),
        reference.poses.frame_orientations(pf),
    );
    let force_heading = push.direction.normalize_or_zero() * (push.impulse / push.duration);
    let t0 = pf as f32 * clip.frame_time;
    let active = ActivePush {
        start: t0,
        end: t0 + push.duration,
        joint,
        force: heading.to_world_dir(force_heading),
    };
    let control = cfg.balance.filter(|_| push.impulse > 0.0).and_then(|b| {
        let rest = reference.poses.frame_positions(0);
        Control::new(skel, body, (&sim, rest), b, (active.start, active.end))
    });
    let mut w = Window {
        reference: &reference,
        push: active,
        cfg,
        control,
    };
    let substeps = (clip.frame_time * cfg.rate_hz - 1e-3).ceil().max(1.0) as usize;
    let dt = clip.frame_time / substeps as f32;
    rig.world.integration_parameters.dt = dt;
    let mut rec = Recorder::new(&reference, &sim, &skel.parents, body, &rig);
    rec.record(&reference, &rig, cfg, 0);
    for f in 0..reference.frames - 1 {
        for s in 0..substeps {
            step(
                &mut rig,
                &mut w,
                f as f32 * clip.frame_time + s as f32 * dt,
                dt,
            );
        }
        if !rec.record(&reference, &rig, cfg, f + 1) {
            return Err(SimError::Diverged { frame: f + 1 });
        }
    }
    let mut r = rec.finish(clip, &reference, pf, w.control.as_ref().map(|c| &c.monitor));
    r.push_duration = push.duration;
    (r.force_heading, r.force_world, r.joint) = (force_heading, w.push.force, joint);
    (r.window_start, r.steps, r.dt) = (start, (reference.frames - 1) * substeps, dt);
    Ok(r)
}

/// The capture's targets for the range and the body built at its first frame.
fn prepare(
    clip: &Clip,
    body: &BodyModel,
    sim: &[bool],
    range: (usize, usize),
    cfg: &SimConfig,
) -> (Reference, Rig) {
    let skel = &clip.skeleton;
    let segs = rig::sim_segments(skel, body);
    let radius: Vec<f32> = (0..skel.len())
        .map(|j| {
            let s = &segs[j];
            if sim[j] {
                rig::capsule_radius(s.mass, s.length())
            } else {
                0.0
            }
        })
        .collect();
    let anchors = rig::body_parents(skel, sim);
    let reference = Reference::new(clip, body, &radius, &anchors, range, cfg.heel);
    let (joint_vel, angvel) = reference.velocities(0);
    // Rapier's linear velocity is the COM's: v_joint + ω × (COM − joint).
    let linvel: Vec<Vec3> = (0..skel.len())
        .map(|j| {
            let r = reference.poses.orientation(0, j) * (segs[j].bone * segs[j].com);
            joint_vel[j] + angvel[j].cross(r)
        })
        .collect();
    let init = InitialState {
        positions: reference.poses.frame_positions(0),
        orientations: reference.poses.frame_orientations(0),
        linvel: &linvel,
        angvel: &angvel,
        sole: &reference.sole,
    };
    let n = skel.len();
    let chain = &reference.chain_off[..n];
    let rig = rig::build(skel, body, &init, chain, reference.ground_y, cfg);
    (reference, rig)
}

/// Gain factor at time `t` around a push: 1 before it, `low` from its start for the reaction
/// delay, then a linear ramp back to 1.
fn reaction_gain(t: f32, push: &ActivePush, cfg: &SimConfig, low: f32) -> f32 {
    let since = t - push.start;
    if since < 0.0 {
        1.0
    } else if since < cfg.reaction_delay {
        low
    } else {
        let a = ((since - cfg.reaction_delay) / cfg.reaction_ramp.max(1e-3)).min(1.0);
        low + (1.0 - low) * a
    }
}

/// One physics step from `t` to `t + dt`.
fn step(rig: &mut Rig, w: &mut Window, t: f32, dt: f32) {
    let (reference, push, cfg) = (w.reference, &w.push, w.cfg);
    let tn = t + dt;
    let pushed = push.force != Vec3::ZERO && t + 1e-6 >= push.start - dt * 0.5;
    let react = if pushed {
        reaction_gain(t, push, cfg, cfg.joint_reaction_gain)
    } else {
        1.0
    };
    match &mut w.control {
        Some(c) => {
            c.monitor.advance(t);
            let (legs, slack) = (&c.legs.is_leg, c.monitor.joint_gain());
            let gain = |j: usize| if legs[j] { slack } else { react * slack };
            set_joint_targets(rig, reference, tn, gain);
            set_root_targets(rig, reference, tn, c.monitor.offset);
            let support = c.monitor.support(t);
            super::support::set_support(rig, support, cfg);
            apply_feed_forward(rig, reference, t + 0.5 * dt, support);
            c.step(rig, reference, tn, dt);
        }
        None => {
            set_joint_targets(rig, reference, tn, |_| react);
            set_root_targets(rig, reference, tn, Vec3::ZERO);
            if pushed {
                rig::set_root_gains(rig, reaction_gain(t, push, cfg, cfg.reaction_gain), cfg);
            }
            apply_feed_forward(rig, reference, t + 0.5 * dt, 1.0);
        }
    }
    if t + 1e-6 >= push.start && t + 1e-6 < push.end {
        let dur = (push.end - push.start).max(dt);
        // Spread J over the whole steps the push covers so the total is exact.
        let n_steps = (dur / dt).round().max(1.0);
        if let Some(h) = rig.bodies[push.joint]
            && let Some(rb) = rig.world.bodies.get_mut(h)
        {
            let point = rb.translation();
            let impulse = push.force * dur / n_steps;
            rb.apply_impulse_at_point(rv(impulse), point, true);
        }
    }
    rig.world.step();
}

/// Joint motor targets at time `t`, gains of joint `j` scaled by `g(j)` (stiffness × g,
/// damping × √g: the same damping ratio, a lower frequency).
fn set_joint_targets(rig: &mut Rig, reference: &Reference, t: f32, g: impl Fn(usize) -> f32) {
    let (f, _) = reference.at(t);
    let n = reference.joints;
    for j in 0..n {
        let Some(h) = rig.joints[j] else { continue };
        let g = g(j);
        let (target, offset) = reference.chain_at(t, j);
        let w = reference.rel_omega[f * n + j];
        let Some(joint) = rig.world.impulse_joints.get_mut(h, false) else {
            continue;
        };
        let d = &mut joint.data;
        d.set_local_frame1(pose(offset, target));
        for (axis, v) in [
            (rapier3d::prelude::JointAxis::AngX, w.x),
            (rapier3d::prelude::JointAxis::AngY, w.y),
            (rapier3d::prelude::JointAxis::AngZ, w.z),
        ] {
            let (k, c) = rig.joint_pd[j];
            d.set_motor(axis, 0.0, v, k * g, c * g.sqrt());
        }
    }
}

/// The anchor at the captured root moved by `offset` (m), the angular spring's frame at the
/// captured pelvis orientation, at time `t`.
fn set_root_targets(rig: &mut Rig, reference: &Reference, t: f32, offset: Vec3) {
    let (p, q) = reference.root_at(t);
    let p = p + offset;
    if let Some(a) = rig.world.bodies.get_mut(rig.anchor) {
        a.set_next_kinematic_position(pose(p, Quat::IDENTITY));
    }
    let (f, _) = reference.at(t);
    let w = q.conjugate() * reference.root_omega[f];
    if let Some(joint) = rig.world.impulse_joints.get_mut(rig.root_spring[1], false) {
        let d = &mut joint.data;
        d.set_local_frame1(pose(Vec3::ZERO, q));
        for (axis, v) in [
            (rapier3d::prelude::JointAxis::AngX, w.x),
            (rapier3d::prelude::JointAxis::AngY, w.y),
            (rapier3d::prelude::JointAxis::AngZ, w.z),
        ] {
            let (k, c) = d
                .motor(axis)
                .map_or((0.0, 0.0), |m| (m.stiffness, m.damping));
            d.set_motor(axis, 0.0, v, k, c);
        }
    }
}

/// The capture's implied external wrench on the pelvis, scaled by `scale` (0–1): force
/// m (a_com − g) and a torque that makes the wrench about the whole-body COM equal dL/dt.
fn apply_feed_forward(rig: &mut Rig, reference: &Reference, t: f32, scale: f32) {
    let force = reference.lerp_at(&reference.force, t) * scale;
    let torque = reference.lerp_at(&reference.torque, t) * scale;
    let com = sim_com(rig).0;
    let Some(h) = rig.bodies[0] else { return };
    let Some(rb) = rig.world.bodies.get_mut(h) else {
        return;
    };
    let c_pelvis = gv(rb.translation()) + gq(*rb.rotation()) * rig.local_com[0];
    rb.reset_forces(false);
    rb.reset_torques(false);
    rb.add_force(rv(force), true);
    rb.add_torque(rv(torque - (c_pelvis - com).cross(force)), true);
}

/// Whole-body COM and COM velocity of the simulated bodies.
pub(super) fn sim_com(rig: &Rig) -> (Vec3, Vec3) {
    let (mut c, mut v, mut m) = (Vec3::ZERO, Vec3::ZERO, 0.0);
    for (j, h) in rig.bodies.iter().enumerate() {
        let Some(rb) = h.and_then(|h| rig.world.bodies.get(h)) else {
            continue;
        };
        let mj = rig.mass[j];
        c += (gv(rb.translation()) + gq(*rb.rotation()) * rig.local_com[j]) * mj;
        v += gv(rb.linvel()) * mj;
        m += mj;
    }
    if m > 0.0 { (c / m, v / m) } else { (c, v) }
}
