//! Client skeletons: checked, mapped onto the database kind whose roles cover them best, and
//! cached by their hash (a game opens many sessions with one character).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use glam::{Quat, Vec3};
use sha2::{Digest, Sha256};
use tonic::Status;

use super::convert;
use super::proto as pb;
use crate::engine::index::Index;
use crate::mocap::retarget::Retarget;
use crate::mocap::{Skeleton, roles};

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
    pub mapping: pb::SkeletonMapping,
}

impl Resolved {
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
            .map(|(j, q)| convert::quat(q, j))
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
        .map(|(t, k)| (t, Retarget::new(client.clone(), k.clone())))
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
    Ok(Resolved {
        topology,
        client,
        retarget,
        leg,
        feet,
        mapping,
    })
}
