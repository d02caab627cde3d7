//! Collects the simulated frames of a window: local rotations, root, COM, sink, support.

use glam::{Quat, Vec3};

use super::outcome::Monitor;
use super::reference::Reference;
use super::rig::Rig;
use super::run::sim_com;
use super::{SimConfig, SimResult, gq, gv};
use crate::mocap::Clip;
use crate::physics::body::BodyModel;

/// Collects the simulated frames.
pub(super) struct Recorder<'a> {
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
    sole: Vec<Vec3>,
    ground_y: f32,
    support: Vec<f32>,
    joint_gap: Vec<f32>,
    body_parent: Vec<Option<usize>>,
}

impl<'a> Recorder<'a> {
    pub fn new(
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
            sole: rig.sole.clone(),
            ground_y: reference.ground_y,
            support: Vec::with_capacity(reference.frames),
            joint_gap: Vec::with_capacity(reference.frames),
            body_parent: rig.body_parent.clone(),
        }
    }

    /// Records window frame `f`; false when the state is no longer finite.
    pub fn record(&mut self, reference: &Reference, rig: &Rig, cfg: &SimConfig, f: usize) -> bool {
        self.support.push(super::support::support_level(rig, cfg));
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
                    let low = (p + q * self.sole[j]).y.min(end.y) - self.radius[j];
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
        self.joint_gap.push(self.gap(reference, rig, f));
        let (c, v) = sim_com(rig);
        self.com.push(c);
        self.com_velocity.push(v);
        ok && c.is_finite() && v.is_finite() && v.length() < 50.0
    }

    /// The widest any joint's pivot has come apart (m) at window frame `f`: the distance
    /// from the pivot on the parent body to the child body's origin.
    fn gap(&self, reference: &Reference, rig: &Rig, f: usize) -> f32 {
        let n = self.joints;
        let get = |j: usize| rig.bodies[j].and_then(|h| rig.world.bodies.get(h));
        (0..n)
            .filter_map(|j| {
                let (c, p) = (get(j)?, get(self.body_parent[j]?)?);
                let pivot = gv(p.translation())
                    + gq(*p.rotation()) * reference.chain_off[f.min(reference.frames - 1) * n + j];
                Some((pivot - gv(c.translation())).length())
            })
            .fold(0.0, f32::max)
    }

    /// The result (the caller fills in the push and the step counts); the monitor of a
    /// physical reaction gives the outcome and the footsteps.
    pub fn finish(
        self,
        base: &Clip,
        reference: &Reference,
        push_frame: usize,
        monitor: Option<&Monitor>,
    ) -> SimResult {
        let frame = |t: f32| ((t / base.frame_time).round() as usize).min(reference.frames - 1);
        SimResult {
            clip: self.to_clip(base, reference),
            window_start: 0,
            push_frame_in_window: push_frame,
            push_duration: 0.0,
            force_heading: Vec3::ZERO,
            force_world: Vec3::ZERO,
            joint: 0,
            com_velocity: self.com_velocity,
            com: self.com,
            ground_y: reference.ground_y,
            max_sink: self.max_sink,
            steps: 0,
            dt: 0.0,
            outcome: monitor.map(Monitor::outcome),
            support: self.support,
            joint_gap: self.joint_gap,
            footsteps: monitor.map_or(Vec::new(), |m| m.steps.clone()),
            recovered_frame: monitor.and_then(|m| m.recovered_at).map(frame),
            fell_frame: monitor.and_then(|m| m.fell_at).map(frame),
        }
    }

    pub fn to_clip(&self, base: &Clip, reference: &Reference) -> Clip {
        Clip {
            skeleton: base.skeleton.clone(),
            frame_time: base.frame_time,
            root_translation: self.root.clone(),
            rotations: self.local.clone(),
            translations: reference.translations.clone(),
        }
    }
}
