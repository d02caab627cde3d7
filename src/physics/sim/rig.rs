//! The physical body: one rapier rigid body per massive segment, spherical joints with motors
//! between them, a kinematic anchor that carries the root spring, and a ground box.
//!
//! Every body's frame is its joint's global frame (origin at the joint pivot, axes of the BVH
//! joint), so a body pose *is* a joint's global pose and local rotations come back as
//! `parent⁻¹ · child`. Masses, centres of mass and inertia come from the segment table of
//! [`BodyModel`]; colliders only touch the ground (no self-collision) and carry no mass.

use glam::{Quat, Vec3};
use rapier3d::prelude::{
    ColliderBuilder, GenericJointBuilder, Group, ImpulseJointHandle, InteractionGroups,
    InteractionTestMode, JointAxesMask, JointAxis, MassProperties, MotorModel, PhysicsWorld,
    RigidBodyBuilder, RigidBodyHandle,
};

use super::{SimConfig, rq, rv};
use crate::mocap::Skeleton;
use crate::mocap::names::{self, Role};
use crate::physics::body::{BodyModel, Segment};

/// Collision group of body parts (they collide with the ground only).
const BODY_GROUP: Group = Group::GROUP_1;
/// Collision group of the ground.
const GROUND_GROUP: Group = Group::GROUP_2;
/// Density (kg/m³) used only to size capsule radii from segment masses.
const TISSUE_DENSITY: f32 = 1000.0;

/// The articulated body inside a rapier world.
pub(crate) struct Rig {
    pub world: PhysicsWorld,
    /// Rigid body of each joint (None: the joint copies the capture).
    pub bodies: Vec<Option<RigidBodyHandle>>,
    /// Motorised joint between each body and its parent body (None for the root and copies).
    pub joints: Vec<Option<ImpulseJointHandle>>,
    /// The nearest simulated ancestor of every joint (None for the root).
    pub body_parent: Vec<Option<usize>>,
    /// The kinematic body following the captured root; the root spring joins it to the pelvis.
    pub anchor: RigidBodyHandle,
    /// The root spring: [linear (world axes), angular (captured pelvis axes)].
    pub root_spring: [ImpulseJointHandle; 2],
    /// Max motor torque (N·m) per joint.
    pub max_torque: Vec<f32>,
    /// Capsule radius (m) per joint (0 without a body).
    pub radius: Vec<f32>,
    /// Start of each body's capsule in its frame (m); it ends at the bone's end.
    pub sole: Vec<Vec3>,
    /// Mass (kg) of each joint's body (0 without a body).
    pub mass: Vec<f32>,
    /// Mass (kg) of the whole body.
    pub total_mass: f32,
    /// Centre of mass of each body in its own frame (m).
    pub local_com: Vec<Vec3>,
    /// Full (stiffness N·m/rad, damping N·m·s/rad) of each joint's motor.
    pub joint_pd: Vec<(f32, f32)>,
}

/// Which joints get a body: the root (it carries the root spring) and every massive joint.
/// Massless joints (fingers, eyes, ASF's zero-length thorax and wrists) copy the capture; a
/// body below one hangs from its nearest simulated ancestor through the captured chain.
pub(crate) fn simulated_joints(skel: &Skeleton, body: &BodyModel) -> Vec<bool> {
    (0..skel.len())
        .map(|j| skel.parents[j].is_none() || body.segments[j].mass > 0.0)
        .collect()
}

/// The nearest simulated strict ancestor of every joint (None for the root).
pub(crate) fn body_parents(skel: &Skeleton, sim: &[bool]) -> Vec<Option<usize>> {
    (0..skel.len())
        .map(|j| {
            let mut a = skel.parents[j];
            while let Some(k) = a {
                if sim[k] {
                    break;
                }
                a = skel.parents[k];
            }
            a
        })
        .collect()
}

/// Capsule radius of a segment: a cylinder of tissue density with the segment's mass and
/// length, clamped to 2–13 cm.
pub(crate) fn capsule_radius(mass: f32, length: f32) -> f32 {
    if length <= 1e-4 {
        return 0.05;
    }
    (mass / (TISSUE_DENSITY * std::f32::consts::PI * length))
        .sqrt()
        .clamp(0.02, 0.13)
}

/// Max joint torque (N·m) for a 70 kg body, by the role of the segment the joint drives;
/// roughly the isometric strength of an adult at that joint.
fn torque_limit(role: Role) -> f32 {
    match role {
        Role::Pelvis | Role::HipJoint | Role::Thigh | Role::LowerSpine | Role::UpperSpine => 400.0,
        Role::Shin => 300.0,
        Role::Foot => 200.0,
        Role::UpperArm | Role::Clavicle => 150.0,
        Role::Forearm | Role::Neck => 80.0,
        Role::Head | Role::Toe => 50.0,
        Role::Hand | Role::Finger | Role::Eye | Role::Extra | Role::Unknown => 30.0,
    }
}

/// A capture's initial state: global pose of every joint, velocity of every segment's COM and
/// angular velocity.
pub(crate) struct InitialState<'a> {
    pub positions: &'a [Vec3],
    pub orientations: &'a [Quat],
    pub linvel: &'a [Vec3],
    pub angvel: &'a [Vec3],
    /// Start of each body's collider in its frame (see `Reference::sole`).
    pub sole: &'a [Vec3],
}

/// Builds the world: bodies at the capture's first pose with its velocities, joints, root
/// spring and a ground box whose top is at `ground_y`.
pub(crate) fn build(
    skel: &Skeleton,
    model: &BodyModel,
    init: &InitialState,
    chain_offsets: &[Vec3],
    ground_y: f32,
    cfg: &SimConfig,
) -> Rig {
    let mut world = PhysicsWorld::new();
    world.integration_parameters.dt = 1.0 / cfg.rate_hz;
    world.integration_parameters.num_solver_iterations = cfg.solver_iterations;
    let roles = names::roles(skel);
    let sim = simulated_joints(skel, model);
    let anchors = body_parents(skel, &sim);
    let n = skel.len();
    let mass_scale = model.total_mass / crate::physics::body::DEFAULT_MASS;
    let mut rig = Rig {
        world,
        bodies: vec![None; n],
        joints: vec![None; n],
        body_parent: anchors.clone(),
        anchor: RigidBodyHandle::invalid(),
        root_spring: [ImpulseJointHandle::invalid(); 2],
        max_torque: roles
            .iter()
            .map(|r| torque_limit(r.0) * mass_scale * cfg.gains.torque_scale)
            .collect(),
        radius: vec![0.0; n],
        sole: init.sole.to_vec(),
        mass: vec![0.0; n],
        total_mass: model.total_mass,
        local_com: vec![Vec3::ZERO; n],
        joint_pd: vec![(0.0, 0.0); n],
    };
    let segs = sim_segments(skel, model);
    let inertia = subtree_inertia(skel, &segs, init);
    for j in (0..n).filter(|&j| sim[j]) {
        add_segment(&mut rig, &segs[j], j, init);
        if let Some(p) = anchors[j] {
            add_motor(&mut rig, (p, j), chain_offsets[j], inertia[j], cfg);
        }
    }
    add_root_spring(&mut rig, init, cfg);
    add_ground(&mut rig, init.positions[0], ground_y, cfg.friction);
    rig
}

/// Mass (kg) given to a root that the body model leaves massless and that has no hip bones to
/// borrow from.
const MASSLESS_ROOT_MASS: f32 = 0.5;

/// The segments as simulated. A root the body model leaves massless (ASF skeletons, whose hip
/// has no bone of its own) takes half the mass of its hip bones, so the root spring acts on a
/// pelvis-sized body instead of a speck carrying the legs and trunk (a light body between
/// heavy ones makes the joint solver drift). Total mass is unchanged.
pub(crate) fn sim_segments(skel: &Skeleton, model: &BodyModel) -> Vec<Segment> {
    let mut segs = model.segments.clone();
    if segs[0].mass > 0.0 {
        return segs;
    }
    let roles = names::roles(skel);
    let mut core = 0.0;
    for c in (1..skel.len()).filter(|&c| skel.parents[c] == Some(0)) {
        if roles[c].0 == Role::HipJoint {
            core += 0.5 * segs[c].mass;
            segs[c].mass *= 0.5;
        }
    }
    segs[0].mass = if core > 0.0 { core } else { MASSLESS_ROOT_MASS };
    segs
}

fn add_segment(rig: &mut Rig, seg: &Segment, j: usize, init: &InitialState) {
    let seg = *seg;
    rig.mass[j] = seg.mass;
    rig.local_com[j] = seg.bone * seg.com;
    let len = seg.length();
    let r = if j == 0 {
        capsule_radius(seg.mass, len).max(0.1)
    } else {
        capsule_radius(seg.mass, len)
    };
    rig.radius[j] = r;
    let (principal, frame) = if len > 1e-4 {
        let i = seg.inertia_local(seg.com);
        let u = seg.bone / len;
        let along = (i * u).dot(u);
        let across = (seg.mass * (seg.r_across * len).powi(2)).max(along);
        (
            Vec3::new(along, across, across),
            Quat::from_rotation_arc(Vec3::X, u),
        )
    } else {
        (Vec3::splat(0.4 * seg.mass * r * r), Quat::IDENTITY)
    };
    let mprops = MassProperties::with_principal_inertia_frame(
        rv(seg.bone * seg.com),
        seg.mass,
        // At least the inertia of a ball of the capsule's radius: very short, light segments
        // (CMU's hip-to-thigh "buttock") otherwise spin under the heavy limb they carry.
        rv(principal.max(Vec3::splat(0.4 * seg.mass * r * r))),
        rq(frame),
    );
    let rb = RigidBodyBuilder::dynamic()
        .pose(pose(init.positions[j], init.orientations[j]))
        .linvel(rv(init.linvel[j]))
        .angvel(rv(init.angvel[j]))
        .additional_mass_properties(mprops)
        .can_sleep(false)
        .build();
    let h = rig.world.bodies.insert(rb);
    let shape = if len > 1e-4 {
        ColliderBuilder::capsule_from_endpoints(rv(init.sole[j]), rv(seg.bone), r)
    } else {
        ColliderBuilder::ball(r)
    };
    let collider = shape
        .density(0.0)
        .friction(1.0)
        .collision_groups(InteractionGroups::new(
            BODY_GROUP,
            GROUND_GROUP,
            InteractionTestMode::And,
        ))
        .build();
    let w = &mut rig.world;
    w.colliders.insert_with_parent(collider, h, &mut w.bodies);
    rig.bodies[j] = Some(h);
}

/// Scalar moment of inertia (kg·m²) of everything a joint carries (its segment and all
/// segments below it) about the joint, at the initial pose: the inertia its motor moves.
fn subtree_inertia(skel: &Skeleton, segs: &[Segment], init: &InitialState) -> Vec<f32> {
    let n = skel.len();
    let mut out = vec![0.0; n];
    for k in 0..n {
        let s = &segs[k];
        if s.mass <= 0.0 {
            continue;
        }
        let c = s.com_world(init.positions[k], init.orientations[k]);
        let own = s.mass * (s.r_across * s.length()).powi(2);
        let mut a = Some(k);
        while let Some(j) = a {
            out[j] += own + s.mass * (c - init.positions[j]).length_squared();
            a = skel.parents[j];
        }
    }
    out
}

/// A motorised spherical joint from body `pair.0` to body `pair.1`, pivot at `offset` in the
/// first body's frame.
fn add_motor(rig: &mut Rig, pair: (usize, usize), offset: Vec3, inertia: f32, cfg: &SimConfig) {
    let (parent, j) = pair;
    let (Some(b1), Some(b2)) = (rig.bodies[parent], rig.bodies[j]) else {
        return;
    };
    let (k, c) = cfg.gains.joint_pd();
    let (k, c) = (k * inertia.max(1e-4), c * inertia.max(1e-4));
    rig.joint_pd[j] = (k, c);
    let mut joint = GenericJointBuilder::new(JointAxesMask::LOCKED_SPHERICAL_AXES)
        .local_frame1(pose(offset, Quat::IDENTITY))
        .local_frame2(pose(Vec3::ZERO, Quat::IDENTITY))
        .contacts_enabled(false);
    for axis in [JointAxis::AngX, JointAxis::AngY, JointAxis::AngZ] {
        joint = joint
            .motor_model(axis, MotorModel::ForceBased)
            .set_motor(axis, 0.0, 0.0, k, c)
            .motor_max_force(axis, rig.max_torque[j]);
    }
    rig.joints[j] = Some(rig.world.impulse_joints.insert(b1, b2, joint.build(), true));
}

fn add_root_spring(rig: &mut Rig, init: &InitialState, cfg: &SimConfig) {
    // The anchor stays world-aligned so the linear spring's axes are the world's (vertical
    // support apart from horizontal guidance); the angular spring's frame on the anchor is
    // turned to the captured pelvis orientation every step.
    let anchor = RigidBodyBuilder::kinematic_position_based()
        .translation(rv(init.positions[0]))
        .build();
    rig.anchor = rig.world.bodies.insert(anchor);
    let pelvis = rig.bodies[0].expect("the root always has a body");
    let lin = [JointAxis::LinX, JointAxis::LinY, JointAxis::LinZ];
    let ang = [JointAxis::AngX, JointAxis::AngY, JointAxis::AngZ];
    let mut joints = [lin, ang].map(|axes| {
        let mut j = GenericJointBuilder::new(JointAxesMask::empty()).contacts_enabled(false);
        for axis in axes {
            j = j.motor_model(axis, MotorModel::ForceBased);
        }
        j.build()
    });
    joints[1].set_local_frame1(pose(Vec3::ZERO, init.orientations[0]));
    let [l, a] = joints;
    let w = &mut rig.world;
    rig.root_spring = [
        w.impulse_joints.insert(rig.anchor, pelvis, l, true),
        w.impulse_joints.insert(rig.anchor, pelvis, a, true),
    ];
    set_root_gains(rig, 1.0, cfg);
}

/// Sets the root spring's gains, the horizontal and angular ones scaled by `g` (the vertical
/// support keeps full strength so the body never drops).
pub(crate) fn set_root_gains(rig: &mut Rig, g: f32, cfg: &SimConfig) {
    let s = &cfg.root;
    if let Some(joint) = rig.world.impulse_joints.get_mut(rig.root_spring[0], false) {
        let d = &mut joint.data;
        for (axis, k, c) in [
            (JointAxis::LinX, s.lin_stiffness * g, s.lin_damping * g),
            (JointAxis::LinY, s.vert_stiffness, s.vert_damping),
            (JointAxis::LinZ, s.lin_stiffness * g, s.lin_damping * g),
        ] {
            d.set_motor(axis, 0.0, 0.0, k, c);
            d.set_motor_max_force(axis, s.max_force);
        }
    }
    if let Some(joint) = rig.world.impulse_joints.get_mut(rig.root_spring[1], false) {
        let d = &mut joint.data;
        for axis in [JointAxis::AngX, JointAxis::AngY, JointAxis::AngZ] {
            let target = d.motor(axis).map_or(0.0, |m| m.target_vel);
            d.set_motor(axis, 0.0, target, s.ang_stiffness * g, s.ang_damping * g);
            d.set_motor_max_force(axis, s.max_torque);
        }
    }
}

fn add_ground(rig: &mut Rig, centre: Vec3, ground_y: f32, friction: f32) {
    let half = 200.0;
    let ground = RigidBodyBuilder::fixed()
        .translation(rv(Vec3::new(centre.x, ground_y - 1.0, centre.z)))
        .build();
    let h = rig.world.bodies.insert(ground);
    let collider = ColliderBuilder::cuboid(half, 1.0, half)
        .friction(friction)
        .collision_groups(InteractionGroups::new(
            GROUND_GROUP,
            BODY_GROUP,
            InteractionTestMode::And,
        ))
        .build();
    let w = &mut rig.world;
    w.colliders.insert_with_parent(collider, h, &mut w.bodies);
}

/// A rapier pose from a glam position and orientation.
pub(crate) fn pose(p: Vec3, q: Quat) -> rapier3d::math::Pose {
    rapier3d::math::Pose::from_parts(rv(p), rq(q))
}
