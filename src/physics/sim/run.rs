//! The simulation loop: set motor targets from the capture, apply the feed-forward wrench and
//! the push, step, record every frame.

use glam::{Quat, Vec3};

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
    let force_world = heading.to_world_dir(force_heading);
    let t0 = pf as f32 * clip.frame_time;
    let active = ActivePush {
        start: t0,
        end: t0 + push.duration,
        joint,
        force: force_world,
    };
    let substeps = (clip.frame_time * cfg.rate_hz - 1e-3).ceil().max(1.0) as usize;
    let dt = clip.frame_time / substeps as f32;
    rig.world.integration_parameters.dt = dt;
    let mut rec = Recorder::new(&reference, &sim, &skel.parents, body, &rig);
    rec.record(&reference, &rig, 0);
    for f in 0..reference.frames - 1 {
        for s in 0..substeps {
            let t = f as f32 * clip.frame_time + s as f32 * dt;
            step(&mut rig, &reference, &active, t, dt, cfg);
        }
        if !rec.record(&reference, &rig, f + 1) {
            return Err(SimError::Diverged { frame: f + 1 });
        }
    }
    Ok(SimResult {
        clip: rec.to_clip(clip, &reference),
        window_start: start,
        push_frame_in_window: pf,
        push_duration: push.duration,
        force_heading,
        force_world,
        joint,
        com_velocity: rec.com_velocity,
        com: rec.com,
        ground_y: reference.ground_y,
        max_sink: rec.max_sink,
        steps: (reference.frames - 1) * substeps,
        dt,
    })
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
    let reference = Reference::new(clip, body, &radius, &anchors, range);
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
fn step(rig: &mut Rig, reference: &Reference, push: &ActivePush, t: f32, dt: f32, cfg: &SimConfig) {
    let tn = t + dt;
    let pushed = push.force != Vec3::ZERO && t + 1e-6 >= push.start - dt * 0.5;
    let joint_gain = if pushed {
        reaction_gain(t, push, cfg, cfg.joint_reaction_gain)
    } else {
        1.0
    };
    set_joint_targets(rig, reference, tn, joint_gain);
    set_root_targets(rig, reference, tn);
    if pushed {
        rig::set_root_gains(rig, reaction_gain(t, push, cfg, cfg.reaction_gain), cfg);
    }
    apply_feed_forward(rig, reference, t + 0.5 * dt);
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

/// Joint motor targets at time `t`, gains scaled by `g` (stiffness × g, damping × √g: the same
/// damping ratio, a lower frequency).
fn set_joint_targets(rig: &mut Rig, reference: &Reference, t: f32, g: f32) {
    let (f, _) = reference.at(t);
    let n = reference.joints;
    for j in 0..n {
        let Some(h) = rig.joints[j] else { continue };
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

fn set_root_targets(rig: &mut Rig, reference: &Reference, t: f32) {
    let (p, q) = reference.root_at(t);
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

/// The capture's implied external wrench on the pelvis: force m (a_com − g) and a torque that
/// makes the wrench about the whole-body COM equal dL/dt.
fn apply_feed_forward(rig: &mut Rig, reference: &Reference, t: f32) {
    let force = reference.lerp_at(&reference.force, t);
    let torque = reference.lerp_at(&reference.torque, t);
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
fn sim_com(rig: &Rig) -> (Vec3, Vec3) {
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

/// Collects the simulated frames.
struct Recorder<'a> {
    sim: &'a [bool],
    parents: &'a [Option<usize>],
    body: &'a BodyModel,
    joints: usize,
    root: Vec<Vec3>,
    local: Vec<Quat>,
    com: Vec<Vec3>,
    com_velocity: Vec<Vec3>,
    max_sink: f32,
    radius: Vec<f32>,
    ground_y: f32,
}

impl<'a> Recorder<'a> {
    fn new(
        reference: &Reference,
        sim: &'a [bool],
        parents: &'a [Option<usize>],
        body: &'a BodyModel,
        rig: &Rig,
    ) -> Self {
        Recorder {
            sim,
            parents,
            body,
            joints: reference.joints,
            root: Vec::with_capacity(reference.frames),
            local: Vec::with_capacity(reference.frames * reference.joints),
            com: Vec::new(),
            com_velocity: Vec::new(),
            max_sink: 0.0,
            radius: rig.radius.clone(),
            ground_y: reference.ground_y,
        }
    }

    /// Records window frame `f`; false when the state is no longer finite.
    fn record(&mut self, reference: &Reference, rig: &Rig, f: usize) -> bool {
        let n = self.joints;
        let mut global = vec![Quat::IDENTITY; n];
        let mut ok = true;
        for j in 0..n {
            let body = if self.sim[j] {
                rig.bodies[j].and_then(|h| rig.world.bodies.get(h))
            } else {
                None
            };
            let local = match (body, self.parents[j]) {
                (Some(rb), parent) => {
                    let q = gq(*rb.rotation()).normalize();
                    global[j] = q;
                    let p = gv(rb.translation());
                    ok &= p.is_finite() && q.is_finite();
                    if j == 0 {
                        self.root.push(p);
                    }
                    let seg = &self.body.segments[j];
                    let end = p + q * seg.bone;
                    let low = p.y.min(end.y) - self.radius[j];
                    self.max_sink = self.max_sink.max(self.ground_y - low);
                    match parent {
                        Some(pj) => global[pj].conjugate() * q,
                        None => q,
                    }
                }
                (None, parent) => {
                    let l = reference.local[f * n + j];
                    global[j] = parent.map_or(l, |pj| global[pj] * l);
                    l
                }
            };
            self.local.push(local);
        }
        let (c, v) = sim_com(rig);
        self.com.push(c);
        self.com_velocity.push(v);
        ok && c.is_finite() && v.is_finite() && v.length() < 50.0
    }

    fn to_clip(&self, base: &Clip, reference: &Reference) -> Clip {
        Clip {
            skeleton: base.skeleton.clone(),
            frame_time: base.frame_time,
            root_translation: self.root.clone(),
            rotations: self.local.clone(),
            translations: reference.translations.clone(),
        }
    }
}
