//! Client skeletons: checked, mapped onto the database kind whose roles cover them best, and
//! cached by their hash (a game opens many sessions with one character).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use glam::{Quat, Vec3};
use sha2::{Digest, Sha256};
use tonic::Status;

use super::convert;
use super::proto as pb;
use crate::engine::Pose;
use crate::engine::index::Index;
use crate::mocap::retarget::Retarget;
use crate::mocap::{Skeleton, footlock, kinematics, roles};

/// Most client skeletons kept mapped; the oldest is dropped beyond this.
const CACHE_LIMIT: usize = 256;
/// Leg lengths (m) a client skeleton in metres can have; outside, its units are not metres.
const LEG_RANGE: (f32, f32) = (0.25, 1.6);

/// A client skeleton mapped onto a database kind.
#[derive(Debug)]
pub struct Resolved {
    pub topology: String,
    pub client: Arc<Skeleton>,
    pub retarget: Retarget,
    /// Leg length (m) of the client's skeleton.
    pub leg: f32,
    /// The client's foot and toe joints (for the floor under its feet).
    pub feet: Vec<usize>,
    /// Thigh, shin and foot of both legs, of the database kind and of the client (for keeping
    /// planted feet planted), when both have two legs.
    pub legs: Option<([[usize; 3]; 2], [[usize; 3]; 2])>,
    /// Leg length (m) of the database kind.
    pub kind_leg: f32,
    pub mapping: pb::SkeletonMapping,
}

impl Resolved {
    /// Reply frames of the database kind as frames of the client's skeleton: retargeted, feet
    /// the database motion plants held where they touched down ([`footlock`]), and raised where
    /// a foot would go below `floor`. Client joints the kind does not drive take `keep`.
    pub fn frames_out(
        &self,
        poses: &[Pose],
        keep: Option<&[Quat]>,
        floor: Option<f32>,
    ) -> Vec<Pose> {
        let r = &self.retarget;
        // One pass over the kind's orientations: the mapping and the kind's ankles from them.
        let mut g = vec![Quat::IDENTITY; r.target.len()];
        let (mut frames, ankles): (Vec<(Vec3, Vec<Quat>)>, Vec<[Vec3; 2]>) = poses
            .iter()
            .map(|p| {
                kinematics::global_rotations_into(&r.target, &p.rotations, &mut g);
                let m = r.map_to_source_from(p.root, &g, keep);
                let ankles = self.legs.map_or([Vec3::ZERO; 2], |(kind, _)| {
                    kind.map(|l| kinematics::joint_position(&r.target, p.root, &g, l[2]))
                });
                ((m.root, m.local), ankles)
            })
            .unzip();
        if let Some((_, client_legs)) = self.legs
            && poses.len() > 2
        {
            let dt = ((poses[poses.len() - 1].time - poses[0].time) / (poses.len() - 1) as f64)
                .max(1e-3) as f32;
            let planted = footlock::contacts(&ankles, dt, self.kind_leg);
            footlock::lock(&self.client, client_legs, &mut frames, &planted);
        }
        let mut g = vec![Quat::IDENTITY; self.client.len()];
        poses
            .iter()
            .zip(frames)
            .map(|(p, (mut root, rotations))| {
                if let Some(floor) = floor {
                    kinematics::global_rotations_into(&self.client, &rotations, &mut g);
                    let lowest = self.lowest_foot(root, &g);
                    if lowest < floor {
                        root.y += floor - lowest;
                    }
                }
                Pose {
                    time: p.time,
                    root,
                    rotations,
                }
            })
            .collect()
    }

    /// Lowest point (m) of the client's feet (foot and toe joints) in a pose, from its global
    /// orientations.
    pub fn lowest_foot(&self, root: Vec3, global: &[Quat]) -> f32 {
        self.feet
            .iter()
            .map(|&j| kinematics::joint_position(&self.client, root, global, j).y)
            .fold(f32::MAX, f32::min)
    }

    /// The database joint a client joint is paired with (for `perturb.joint`).
    pub fn database_joint(&self, client_joint: &str) -> Option<String> {
        let j = self.client.index_of(client_joint)?;
        let t = self.retarget.target_of(j)?;
        Some(self.retarget.target.names[t].clone())
    }
}

/// The cache of mapped client skeletons.
#[derive(Default)]
pub struct Resolver {
    cache: Mutex<HashMap<String, (u64, Arc<Resolved>)>>,
    clock: std::sync::atomic::AtomicU64,
}

impl Resolver {
    /// Maps a client skeleton (cached by hash). INVALID_ARGUMENT with the reason for a
    /// skeleton that is malformed, not in metres, not Y-up or has no body to map.
    pub fn resolve(&self, s: &pb::ClientSkeleton, index: &Index) -> Result<Arc<Resolved>, Status> {
        let skel = client_skeleton(s)?;
        let hash = skeleton_hash(&skel);
        let tick = self
            .clock
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        if let Some((t, r)) = self.cache.lock().expect("cache lock").get_mut(&hash) {
            *t = tick;
            return Ok(r.clone());
        }
        let r = Arc::new(map_onto_database(skel, hash.clone(), index)?);
        let mut c = self.cache.lock().expect("cache lock");
        if c.len() >= CACHE_LIMIT
            && let Some(old) = c.iter().min_by_key(|(_, v)| v.0).map(|(k, _)| k.clone())
        {
            c.remove(&old);
        }
        c.insert(hash, (tick, r.clone()));
        Ok(r)
    }

    /// A skeleton mapped before, by its hash (`SkeletonMapping.skeleton_hash`), while cached.
    pub fn get(&self, hash: &str) -> Option<Arc<Resolved>> {
        self.cache
            .lock()
            .expect("cache lock")
            .get(hash)
            .map(|(_, r)| r.clone())
    }
}

fn invalid(m: impl Into<String>) -> Status {
    Status::invalid_argument(m.into())
}

/// The domain skeleton of a client skeleton, checked.
fn client_skeleton(s: &pb::ClientSkeleton) -> Result<Skeleton, Status> {
    let as_pb = pb::Skeleton {
        joints: s.joints.clone(),
        ..Default::default()
    };
    let mut skel =
        convert::skeleton_from_pb(&as_pb).map_err(|e| invalid(format!("open.skeleton: {e}")))?;
    if skel.len() > 512 {
        return Err(invalid(format!(
            "open.skeleton has {} joints; at most 512",
            skel.len()
        )));
    }
    if let Some(j) = skel.offsets.iter().position(|o| !o.is_finite()) {
        return Err(invalid(format!(
            "open.skeleton joint {j} ({}) has a non-finite offset",
            skel.names[j]
        )));
    }
    if !s.reference.is_empty() {
        if s.reference.len() != skel.len() {
            return Err(invalid(format!(
                "open.skeleton.reference has {} rotations, the skeleton {} joints",
                s.reference.len(),
                skel.len()
            )));
        }
        let q: Vec<Quat> = s
            .reference
            .iter()
            .enumerate()
            .map(|(j, q)| {
                convert::unit(Quat::from_xyzw(q.x, q.y, q.z, q.w), || {
                    format!("open.skeleton.reference[{j}]")
                })
            })
            .collect::<Result<_, _>>()?;
        skel.reference = Some(q);
    }
    Ok(skel)
}

/// Hash of everything the mapping depends on.
fn skeleton_hash(s: &Skeleton) -> String {
    let mut h = Sha256::new();
    for (i, n) in s.names.iter().enumerate() {
        h.update(n.as_bytes());
        h.update([0]);
        h.update(s.parents[i].map_or(-1i64, |p| p as i64).to_le_bytes());
        for v in s.offsets[i].to_array() {
            h.update(v.to_le_bytes());
        }
    }
    for q in s.reference.iter().flatten() {
        for v in q.to_array() {
            h.update(v.to_le_bytes());
        }
    }
    h.finalize()[..8]
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Checks the client skeleton's body, then picks the database kind with the best coverage
/// (ties: the kind with more clips).
fn map_onto_database(skel: Skeleton, hash: String, index: &Index) -> Result<Resolved, Status> {
    let map = roles::solve(&skel);
    if !map.from_structure || map.core_coverage() < 0.5 {
        return Err(invalid(format!(
            "open.skeleton: no humanoid body found ({:.0} % of the core roles: {})",
            map.core_coverage() * 100.0,
            map.warnings.join("; ")
        )));
    }
    let (pos, _) = roles::reference_pose(&skel);
    let pelvis = pos[map.pelvis];
    let head = map.find(
        crate::mocap::names::Role::Head,
        crate::mocap::names::Side::Center,
    );
    if let Some(h) = head
        && (pos[h] - pelvis).dot(Vec3::Y) <= 0.0
    {
        return Err(invalid(
            "open.skeleton: the head is not above the pelvis in the rest pose; offsets must be \
             Y-up (or give a standing open.skeleton.reference)",
        ));
    }
    let leg = roles::leg_length(&skel).unwrap_or(0.0);
    if !(LEG_RANGE.0..=LEG_RANGE.1).contains(&leg) {
        return Err(invalid(format!(
            "open.skeleton: leg length {leg:.3} is not a human's in metres ({}–{} m); send \
             offsets in metres",
            LEG_RANGE.0, LEG_RANGE.1
        )));
    }
    let client = Arc::new(skel);
    let clips_of = |t: &str| index.clips.iter().filter(|c| c.topology == t).count();
    let best = index
        .skeletons
        .iter()
        // The engine scales the kind to the client's height (`Engine::session`), so the
        // pelvis's positions need no scaling here.
        .map(|(t, k)| (t, Retarget::new(client.clone(), k.clone()).at_source_size()))
        .max_by(|a, b| {
            a.1.coverage
                .total_cmp(&b.1.coverage)
                .then(clips_of(a.0).cmp(&clips_of(b.0)))
                .then(b.0.cmp(a.0))
        })
        .ok_or_else(|| Status::failed_precondition("the database holds no skeleton kind"))?;
    let (topology, retarget) = (best.0.clone(), best.1);
    let mapping = pb::SkeletonMapping {
        topology: topology.clone(),
        coverage: retarget.coverage,
        confidence: map.overall_confidence(),
        roles: client
            .names
            .iter()
            .zip(map.roles.iter().zip(&map.confidence))
            .map(|(n, ((r, s), c))| pb::JointRole {
                joint: n.clone(),
                role: format!("{r:?}"),
                side: format!("{s:?}"),
                confidence: *c,
            })
            .collect(),
        pairs: retarget
            .pairs
            .iter()
            .map(|(c, d)| pb::JointPair {
                client_joint: c.clone(),
                database_joint: d.clone(),
            })
            .collect(),
        warnings: retarget.warnings.clone(),
        skeleton_hash: hash,
    };
    let feet = (0..client.len())
        .filter(|&j| {
            matches!(
                map.roles[j].0,
                crate::mocap::names::Role::Foot | crate::mocap::names::Role::Toe
            )
        })
        .collect();
    let kind_map = roles::solve(&retarget.target);
    let legs = footlock::legs(&kind_map).zip(footlock::legs(&map));
    let kind_leg = kind_map.leg_length(&retarget.target).unwrap_or(leg);
    Ok(Resolved {
        topology,
        client,
        retarget,
        leg,
        feet,
        legs,
        kind_leg,
        mapping,
    })
}
