//! One step of the physical reaction: read the body, find the feet on the ground, advance the
//! [`Monitor`], and let the balance rules change the legs' targets.

use glam::Vec3;

use super::BalanceConfig;
use super::balance::{self, BodyState, Legs};
use super::outcome::{Monitor, Observation, Phase};
use super::reference::Reference;
use super::rig::Rig;
use super::stance;
use crate::mocap::Skeleton;
use crate::mocap::names::{self, Role};
use crate::physics::body::BodyModel;

/// The balance controller of one simulated window.
pub(crate) struct Control {
    pub legs: Legs,
    cfg: BalanceConfig,
    pub monitor: Monitor,
    /// The bodies of each foot (foot and toes) with their bone vectors (m, body frame).
    feet: [Vec<(usize, Vec3)>; 2],
}

impl Control {
    /// None when the skeleton has no usable legs.
    pub fn new(
        skel: &Skeleton,
        body: &BodyModel,
        (sim, rest): (&[bool], &[Vec3]),
        cfg: BalanceConfig,
        (push_start, push_end): (f32, f32),
    ) -> Option<Control> {
        let legs = Legs::find(skel, sim, rest)?;
        let roles = names::roles(skel);
        let feet = legs.legs.map(|leg| {
            (0..skel.len())
                .filter(|&j| {
                    sim[j]
                        && (j == leg.ankle
                            || (roles[j].0 == Role::Toe && skel.parents[j] == Some(leg.ankle)))
                })
                .map(|j| (j, body.segments[j].bone))
                .collect()
        });
        Some(Control {
            legs,
            cfg,
            monitor: Monitor::new(cfg, push_start, push_end),
            feet,
        })
    }

    /// Before the physics step from `t` (s from the window start): the monitor's phase
    /// advances and, while the body is on its own, the legs' targets change.
    pub fn step(&mut self, rig: &mut Rig, reference: &Reference, t: f32, dt: f32) {
        stance::reset(rig);
        if self.monitor.phase == Phase::Assisted && t + 1e-6 < self.monitor.push_start() {
            return;
        }
        let s = BodyState::read(rig);
        let lows = self
            .feet
            .each_ref()
            .map(|bodies| foot_low(rig, &s, bodies, reference.ground_y));
        let contact = self.monitor.contacts(lows, dt);
        let fb = balance::feedback(&s, reference, &self.legs, t, contact);
        let (f, _) = reference.at(t);
        let top = self.legs.trunk_top;
        let (ref_root, _) = reference.root_at(t);
        let flat = |v: Vec3| Vec3::new(v.x, 0.0, v.z);
        let obs = Observation {
            t,
            feedback: fb,
            pelvis_height: s.pos[0].y - reference.ground_y,
            ref_pelvis_height: ref_root.y - reference.ground_y,
            tilt: balance::trunk_tilt(s.pos[0], s.pos[top]),
            ref_tilt: balance::trunk_tilt(
                reference.poses.position(f, 0),
                reference.poses.position(f, top),
            ),
            feet: self.legs.legs.map(|l| s.pos[l.ankle]),
            pelvis_offset: flat(s.pos[0] - ref_root),
        };
        self.monitor.update(&obs);
        let w = self.monitor.feedback_weight(t);
        balance::apply(rig, reference, (&self.legs, &self.cfg), &s, &fb, (t, w));
        if w > 0.0 && self.cfg.leg_force > 0.0 {
            let force = stance::virtual_force(rig, reference, &s, &self.cfg, t);
            let shares = stance::load_shares(&s, &self.legs, contact);
            stance::apply(
                rig,
                &self.legs,
                &s,
                force * (w * self.cfg.leg_force),
                shares,
            );
        }
    }
}

/// Lowest point (m) over the ground of the foot bodies that touch it (per rapier's contact
/// graph); infinite when none touches.
fn foot_low(rig: &Rig, s: &BodyState, bodies: &[(usize, Vec3)], ground_y: f32) -> f32 {
    let touching = |j: usize| {
        let Some(rb) = rig.bodies[j].and_then(|h| rig.world.bodies.get(h)) else {
            return false;
        };
        rb.colliders().iter().any(|&c| {
            rig.world
                .contact_pairs_with(c)
                .any(|p| p.has_any_active_contact())
        })
    };
    bodies
        .iter()
        .filter(|&&(j, _)| touching(j))
        .map(|&(j, bone)| {
            let (p, q) = (s.pos[j], s.rot[j]);
            (p + q * rig.sole[j]).y.min((p + q * bone).y) - rig.radius[j] - ground_y
        })
        .fold(f32::INFINITY, f32::min)
}
