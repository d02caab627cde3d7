//! The one place proto messages become domain values and back, and where every client input is
//! validated. A rejected input gives `INVALID_ARGUMENT` with a reason naming the field.

use glam::{Quat, Vec3};
use tonic::Status;

use super::catalog;
use super::proto as pb;
use crate::engine::index::Index;
use crate::engine::nominal::PathPoint;
use crate::engine::{self, ForceFrame, Perturbation, Pose};
use crate::labels::{Direction, Exertion, MAX_IMPULSE, MotionType, Strength, SubsetKey};
use crate::mocap::Skeleton;

/// Largest |coordinate| (m) a root position may have.
pub const MAX_COORD: f32 = 10_000.0;
/// Quaternion norms accepted (then renormalised).
pub const QUAT_NORM: (f32, f32) = (0.99, 1.01);
/// Body mass (kg) and height (m) ranges; 0 picks the defaults.
pub const MASS_RANGE: (f32, f32) = (20.0, 300.0);
pub const HEIGHT_RANGE: (f32, f32) = (0.5, 2.5);
pub const DEFAULT_MASS: f32 = 70.0;
pub const DEFAULT_HEIGHT: f32 = 1.78;
/// Longest force duration (s).
pub const MAX_DURATION: f32 = 1.0;

fn invalid(reason: impl Into<String>) -> Status {
    Status::invalid_argument(reason)
}

fn vec3(v: Option<&pb::Vec3>, field: &str) -> Result<Vec3, Status> {
    let v = v.ok_or_else(|| invalid(format!("{field} is missing")))?;
    let v = Vec3::new(v.x, v.y, v.z);
    if !v.is_finite() {
        return Err(invalid(format!("{field} is not finite: {v}")));
    }
    Ok(v)
}

pub fn pb_vec3(v: Vec3) -> pb::Vec3 {
    pb::Vec3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

/// Mass and height of an `Open`, defaults applied and ranges checked.
pub fn body(open: &pb::Open) -> Result<(f32, f32), Status> {
    let pick = |v: f32, d: f32, (lo, hi): (f32, f32), name: &str, unit: &str| {
        if v == 0.0 {
            Ok(d)
        } else if v.is_finite() && (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(invalid(format!(
                "open.{name} = {v} {unit} is outside [{lo}, {hi}]"
            )))
        }
    };
    Ok((
        pick(open.mass, DEFAULT_MASS, MASS_RANGE, "mass", "kg")?,
        pick(open.height, DEFAULT_HEIGHT, HEIGHT_RANGE, "height", "m")?,
    ))
}

/// A client pose, checked against the skeleton's joint count and the previous pose's time.
pub fn pose(p: &pb::Pose, joints: usize, prev_time: Option<f64>) -> Result<Pose, Status> {
    pose_into(p, joints, prev_time, Vec::with_capacity(joints))
}

/// [`pose`], its rotations written into `rotations` (cleared first): a session's stream reuses
/// the storage its history let go ([`crate::engine::Session::take_rotation_buffer`]).
pub fn pose_into(
    p: &pb::Pose,
    joints: usize,
    prev_time: Option<f64>,
    mut rotations: Vec<Quat>,
) -> Result<Pose, Status> {
    rotations.clear();
    if !p.time.is_finite() {
        return Err(invalid(format!("pose.time is not finite: {}", p.time)));
    }
    if let Some(prev) = prev_time.filter(|&t| p.time <= t) {
        return Err(invalid(format!(
            "pose.time {} is not after the previous pose's {prev} (timestamps must increase)",
            p.time
        )));
    }
    let root = vec3(p.root.as_ref(), "pose.root")?;
    if root.abs().max_element() > MAX_COORD {
        return Err(invalid(format!("pose.root {root} is beyond {MAX_COORD} m")));
    }
    match (p.rotations.is_empty(), p.rotation_xyzw.is_empty()) {
        (false, false) => {
            return Err(invalid(
                "pose sets both rotations and rotation_xyzw: set one of them",
            ));
        }
        (_, true) => {
            if p.rotations.len() != joints {
                return Err(invalid(format!(
                    "pose has {} rotations, the skeleton has {joints} joints",
                    p.rotations.len()
                )));
            }
            for (j, q) in p.rotations.iter().enumerate() {
                rotations.push(quat(q, j)?);
            }
        }
        (true, false) => {
            if p.rotation_xyzw.len() != 4 * joints {
                return Err(invalid(format!(
                    "pose.rotation_xyzw has {} floats, the skeleton's {joints} joints need {}",
                    p.rotation_xyzw.len(),
                    4 * joints
                )));
            }
            for (j, c) in p.rotation_xyzw.chunks_exact(4).enumerate() {
                let q = Quat::from_xyzw(c[0], c[1], c[2], c[3]);
                rotations.push(unit(q, || {
                    format!("pose.rotation_xyzw[{}..{}] (joint {j})", 4 * j, 4 * j + 4)
                })?);
            }
        }
    }
    Ok(Pose {
        time: p.time,
        root,
        rotations,
    })
}

pub(crate) fn quat(q: &pb::Quat, j: usize) -> Result<Quat, Status> {
    unit(Quat::from_xyzw(q.x, q.y, q.z, q.w), || {
        format!("pose.rotations[{j}]")
    })
}

/// `q` renormalised, or why it is not a rotation (`field` names it).
#[inline]
pub(crate) fn unit(q: Quat, field: impl Fn() -> String) -> Result<Quat, Status> {
    if !q.is_finite() {
        return Err(invalid(format!("{} is not finite", field())));
    }
    let n = q.length();
    if !(QUAT_NORM.0..=QUAT_NORM.1).contains(&n) {
        return Err(invalid(format!(
            "{} has norm {n}, not a unit quaternion (accepted {:?})",
            field(),
            QUAT_NORM
        )));
    }
    Ok(q / n)
}

/// How a session writes its poses' rotations (`Open.pose_encoding`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PoseEncoding {
    /// One `Quat` message a joint (`Pose.rotations`).
    #[default]
    Messages,
    /// The floats packed (`Pose.rotation_xyzw`).
    Packed,
}

impl PoseEncoding {
    /// The `PoseEncoding` field value that asks for this encoding.
    pub fn proto(self) -> i32 {
        match self {
            PoseEncoding::Messages => pb::PoseEncoding::Messages as i32,
            PoseEncoding::Packed => pb::PoseEncoding::Packed as i32,
        }
    }
}

/// The reply encoding an `Open` asks for.
pub fn pose_encoding(open: &pb::Open) -> Result<PoseEncoding, Status> {
    pose_encoding_of(open.pose_encoding, "open.pose_encoding")
}

/// A `PoseEncoding` field's value (`field` names it).
pub fn pose_encoding_of(value: i32, field: &str) -> Result<PoseEncoding, Status> {
    match pb::PoseEncoding::try_from(value) {
        Ok(pb::PoseEncoding::Unspecified | pb::PoseEncoding::Messages) => {
            Ok(PoseEncoding::Messages)
        }
        Ok(pb::PoseEncoding::Packed) => Ok(PoseEncoding::Packed),
        Err(_) => Err(invalid(format!("{field} = {value} is not a PoseEncoding"))),
    }
}

/// A pose's rotations, whichever form it carries them in (not checked: a client reading the
/// server's replies).
pub fn pb_rotations(p: &pb::Pose) -> Vec<Quat> {
    if p.rotation_xyzw.is_empty() {
        p.rotations
            .iter()
            .map(|q| Quat::from_xyzw(q.x, q.y, q.z, q.w))
            .collect()
    } else {
        p.rotation_xyzw
            .chunks_exact(4)
            .map(|c| Quat::from_xyzw(c[0], c[1], c[2], c[3]))
            .collect()
    }
}

pub fn pb_pose(p: &Pose, encoding: PoseEncoding) -> pb::Pose {
    pb_pose_of(p.time, p.root, &p.rotations, encoding)
}

/// A pose message from its parts (time s, root translation m, local rotations).
pub fn pb_pose_of(time: f64, root: Vec3, rotations: &[Quat], encoding: PoseEncoding) -> pb::Pose {
    let (rotations, rotation_xyzw) = match encoding {
        PoseEncoding::Messages => (rotations.iter().map(|&q| pb_quat(q)).collect(), Vec::new()),
        PoseEncoding::Packed => {
            // Sized at once (a flat map's collect grows its vector step by step).
            let mut xyzw = Vec::with_capacity(4 * rotations.len());
            for q in rotations {
                xyzw.extend_from_slice(&q.to_array());
            }
            (Vec::new(), xyzw)
        }
    };
    pb::Pose {
        time,
        root: Some(pb_vec3(root)),
        rotations,
        rotation_xyzw,
    }
}

pub fn pb_quat(q: Quat) -> pb::Quat {
    pb::Quat {
        x: q.x,
        y: q.y,
        z: q.z,
        w: q.w,
    }
}

/// Frame `f` of a clip as a pose message at `time` seconds.
pub fn pb_clip_pose(
    clip: &crate::mocap::Clip,
    f: usize,
    time: f64,
    encoding: PoseEncoding,
) -> pb::Pose {
    pb_pose_of(
        time,
        clip.root_translation[f],
        clip.frame_rotations(f),
        encoding,
    )
}

pub fn exertion(e: i32) -> Option<Exertion> {
    match pb::Exertion::try_from(e).ok()? {
        pb::Exertion::Unspecified => None,
        pb::Exertion::Back => Some(Exertion::Back),
        pb::Exertion::Waist => Some(Exertion::Waist),
        pb::Exertion::LeftShoulder => Some(Exertion::LeftShoulder),
        pb::Exertion::RightShoulder => Some(Exertion::RightShoulder),
    }
}

pub fn pb_exertion(e: Exertion) -> pb::Exertion {
    match e {
        Exertion::Back => pb::Exertion::Back,
        Exertion::Waist => pb::Exertion::Waist,
        Exertion::LeftShoulder => pb::Exertion::LeftShoulder,
        Exertion::RightShoulder => pb::Exertion::RightShoulder,
    }
}

/// A perturbation, checked: a known target, a finite non-zero force, a duration in (0, 1] s and
/// an impulse no larger than [`MAX_IMPULSE`].
pub fn perturbation(p: &pb::Perturb, skel: &Skeleton) -> Result<Perturbation, Status> {
    use pb::perturb::Target;
    let joint = match &p.target {
        None => return Err(invalid("perturb.target is missing (exertion or joint)")),
        Some(Target::Exertion(e)) => exertion(*e).ok_or_else(|| {
            invalid(format!(
                "perturb.exertion {e} is not a known exertion point"
            ))
        })?,
        Some(Target::Joint(name)) => joint_exertion(name, skel)?,
    };
    let force = vec3(p.force.as_ref(), "perturb.force")?;
    if force.length() <= 0.0 {
        return Err(invalid("perturb.force is zero"));
    }
    if !(p.duration.is_finite() && p.duration > 0.0 && p.duration <= MAX_DURATION) {
        return Err(invalid(format!(
            "perturb.duration = {} s is outside (0, {MAX_DURATION}]",
            p.duration
        )));
    }
    let impulse = force.length() * p.duration;
    if impulse > MAX_IMPULSE {
        return Err(invalid(format!(
            "perturb impulse |force|·duration = {impulse:.1} N·s exceeds {MAX_IMPULSE} N·s"
        )));
    }
    let frame = match pb::ForceFrame::try_from(p.frame) {
        Ok(pb::ForceFrame::Unspecified | pb::ForceFrame::World) => ForceFrame::World,
        Ok(pb::ForceFrame::Heading) => ForceFrame::Heading,
        Err(_) => {
            return Err(invalid(format!(
                "perturb.frame {} is not a known frame",
                p.frame
            )));
        }
    };
    let intended_path = p
        .intended_path
        .iter()
        .enumerate()
        .map(|(i, q)| {
            Ok(PathPoint {
                time: q.time,
                position: vec3(
                    q.position.as_ref(),
                    &format!("perturb.intended_path[{i}].position"),
                )?,
            })
        })
        .collect::<Result<Vec<_>, Status>>()?;
    crate::engine::nominal::check_path(&intended_path)
        .map_err(|e| invalid(format!("perturb.{e}")))?;
    Ok(Perturbation {
        joint,
        force,
        frame,
        duration: p.duration,
        intended_path,
    })
}

/// The exertion point a joint name stands for on this skeleton.
fn joint_exertion(name: &str, skel: &Skeleton) -> Result<Exertion, Status> {
    let j = skel.index_of(name).ok_or_else(|| {
        invalid(format!(
            "perturb.joint {name:?} is not a joint of the skeleton"
        ))
    })?;
    Exertion::ALL
        .iter()
        .copied()
        .find(|e| e.joint(skel) == Some(j))
        .ok_or_else(|| {
            let ok: Vec<String> = Exertion::ALL
                .iter()
                .filter_map(|e| e.joint(skel).map(|j| skel.names[j].clone()))
                .collect();
            invalid(format!(
                "perturb.joint {name:?} is not an exertion joint (one of {})",
                ok.join(", ")
            ))
        })
}

pub fn motion(m: i32) -> Option<MotionType> {
    match pb::MotionType::try_from(m).ok()? {
        pb::MotionType::Unspecified => None,
        pb::MotionType::Walk => Some(MotionType::Walk),
        pb::MotionType::Run => Some(MotionType::Run),
        pb::MotionType::Jump => Some(MotionType::Jump),
    }
}

pub fn pb_motion(m: MotionType) -> pb::MotionType {
    match m {
        MotionType::Walk => pb::MotionType::Walk,
        MotionType::Run => pb::MotionType::Run,
        MotionType::Jump => pb::MotionType::Jump,
    }
}

pub fn pb_key(k: &SubsetKey) -> pb::SubsetKey {
    pb::SubsetKey {
        motion: pb_motion(k.motion) as i32,
        exertion: pb_exertion(k.exertion) as i32,
        strength: match k.strength {
            Strength::A => pb::Strength::A,
            Strength::B => pb::Strength::B,
            Strength::C => pb::Strength::C,
        } as i32,
        direction: match k.direction {
            Direction::Front => pb::Direction::Front,
            Direction::Back => pb::Direction::Back,
            Direction::Left => pb::Direction::Left,
            Direction::Right => pb::Direction::Right,
        } as i32,
    }
}

pub fn pb_retrieval(
    event_id: u64,
    r: &engine::Reaction,
    total_us: u32,
    index: &Index,
) -> pb::Retrieval {
    let t = &r.timings;
    let q = &r.retrieval;
    pb::Retrieval {
        event_id,
        clip_id: q.clip_id,
        clip_name: q.clip_name.clone(),
        db_event_id: q.event_id,
        subset: Some(pb_key(&q.subset)),
        layered: q.layered,
        fallback: q.fallback_from.is_some(),
        requested: Some(pb_key(q.fallback_from.as_ref().unwrap_or(&q.subset))),
        score: q.score,
        cost: q.cost,
        delta_l: Some(pb_vec3(r.delta_l)),
        runner_ups: q
            .runner_ups
            .iter()
            .map(|u| pb::Candidate {
                clip_id: index
                    .events
                    .iter()
                    .find(|e| e.id == u.event_id)
                    .map_or(0, |e| index.clips[e.clip].id),
                db_event_id: u.event_id,
                score: u.score,
                cost: u.cost,
            })
            .collect(),
        timings: Some(pb::StageTimings {
            motion_us: t.motion_us as u32,
            classify_us: t.classify_us as u32,
            predict_us: t.predict_us as u32,
            locate_us: t.locate_us as u32,
            retrieve_us: t.retrieve_us as u32,
            blend_us: t.blend_us as u32,
            total_us,
        }),
    }
}

pub fn pb_kind(k: &catalog::KindInfo) -> pb::SkeletonKind {
    pb::SkeletonKind {
        topology: k.topology.clone(),
        joints: k.joints as u32,
        root: k.root.clone(),
        clips: k.clips as u32,
        events: k.events as u32,
    }
}

pub fn pb_clip(c: &catalog::ClipInfo) -> pb::ClipInfo {
    pb::ClipInfo {
        id: c.id,
        name: c.name.clone(),
        topology: c.topology.clone(),
        motion: pb_motion(c.motion) as i32,
        frames: c.frames as u32,
        frame_time: c.frame_time,
        duration: c.duration,
        events: c.events as u32,
        mass: c.mass,
        height: c.height,
    }
}

pub fn pb_skeleton(s: &catalog::SkeletonInfo) -> pb::Skeleton {
    pb::Skeleton {
        topology: s.topology.clone(),
        joints: s
            .joints
            .iter()
            .map(|j| pb::Joint {
                name: j.name.clone(),
                parent: j.parent,
                offset: Some(pb_vec3(Vec3::from_array(j.offset))),
            })
            .collect(),
        exertion_joints: s
            .exertion_joints
            .iter()
            .map(|(e, j)| pb::ExertionJoint {
                exertion: pb_exertion(*e) as i32,
                joint: j.clone(),
            })
            .collect(),
    }
}

/// An engine error as a status: bad input → INVALID_ARGUMENT, missing data → FAILED_PRECONDITION.
pub fn engine_status(e: engine::EngineError) -> Status {
    match e {
        engine::EngineError::InvalidInput(m) => Status::invalid_argument(m),
        engine::EngineError::NoData(m) => Status::failed_precondition(m),
    }
}

/// A skeleton received from a server, as a domain skeleton with the standard BVH channel layout
/// (for writing what a client received as BVH).
pub fn skeleton_from_pb(s: &pb::Skeleton) -> Result<Skeleton, String> {
    let n = s.joints.len();
    if n == 0 {
        return Err("skeleton has no joints".into());
    }
    let mut parents = Vec::with_capacity(n);
    for (i, j) in s.joints.iter().enumerate() {
        parents.push(match (i, j.parent) {
            (0, -1) => None,
            (0, p) => return Err(format!("root has parent {p}")),
            (i, p) if p >= 0 && (p as usize) < i => Some(p as usize),
            (i, p) => return Err(format!("joint {i} has parent {p}, not an earlier joint")),
        });
    }
    let offsets = s
        .joints
        .iter()
        .map(|j| j.offset.map_or(Vec3::ZERO, |o| Vec3::new(o.x, o.y, o.z)))
        .collect();
    Ok(Skeleton {
        names: s.joints.iter().map(|j| j.name.clone()).collect(),
        parents,
        offsets,
        end_sites: vec![],
        channels: crate::mocap::bvh::standard_layout(n),
        reference: None,
    })
}
