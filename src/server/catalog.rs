//! What the listing calls answer, in domain terms (serde for the JSON API; `convert` turns them
//! into proto messages for gRPC).

use serde::Serialize;

use crate::engine::index::Index;
use crate::labels::{Exertion, MotionType};
use crate::mocap::Skeleton;

/// A skeleton kind of the database.
#[derive(Clone, Debug, Serialize)]
pub struct KindInfo {
    pub topology: String,
    pub joints: usize,
    pub root: String,
    pub clips: usize,
    pub events: usize,
}

/// A clip of the database.
#[derive(Clone, Debug, Serialize)]
pub struct ClipInfo {
    pub id: i64,
    pub name: String,
    pub topology: String,
    pub motion: MotionType,
    pub frames: usize,
    pub frame_time: f32,
    pub duration: f32,
    pub events: usize,
    pub mass: f32,
    pub height: f32,
}

/// A joint of a skeleton (metres).
#[derive(Clone, Debug, Serialize)]
pub struct JointInfo {
    pub name: String,
    pub parent: i32,
    pub offset: [f32; 3],
}

/// A skeleton with its exertion joints.
#[derive(Clone, Debug, Serialize)]
pub struct SkeletonInfo {
    pub topology: String,
    pub joints: Vec<JointInfo>,
    pub exertion_joints: Vec<(Exertion, String)>,
}

/// Every skeleton kind, sorted by topology id.
pub fn kinds(index: &Index) -> Vec<KindInfo> {
    let mut out: Vec<KindInfo> = index
        .skeletons
        .iter()
        .map(|(t, s)| KindInfo {
            topology: t.clone(),
            joints: s.len(),
            root: s.names.first().cloned().unwrap_or_default(),
            clips: index.clips.iter().filter(|c| &c.topology == t).count(),
            events: index
                .events
                .iter()
                .filter(|e| &index.clips[e.clip].topology == t)
                .count(),
        })
        .collect();
    out.sort_by(|a, b| a.topology.cmp(&b.topology));
    out
}

/// Clips, filtered by topology and motion type when given.
pub fn clips(index: &Index, topology: Option<&str>, motion: Option<MotionType>) -> Vec<ClipInfo> {
    let mut events = vec![0usize; index.clips.len()];
    for e in &index.events {
        events[e.clip] += 1;
    }
    index
        .clips
        .iter()
        .enumerate()
        .filter(|(_, c)| topology.is_none_or(|t| c.topology == t))
        .filter(|(_, c)| motion.is_none_or(|m| c.motion == m))
        .map(|(i, c)| ClipInfo {
            id: c.id,
            name: c.name.clone(),
            topology: c.topology.clone(),
            motion: c.motion,
            frames: c.clip.frames(),
            frame_time: c.clip.frame_time,
            duration: c.clip.duration(),
            events: events[i],
            mass: c.mass,
            height: c.height,
        })
        .collect()
}

/// A skeleton kind in full, or `None` when the topology is unknown.
pub fn skeleton(index: &Index, topology: &str) -> Option<SkeletonInfo> {
    let s: &Skeleton = index.skeletons.get(topology)?;
    let joints = (0..s.len())
        .map(|j| JointInfo {
            name: s.names[j].clone(),
            parent: s.parents[j].map_or(-1, |p| p as i32),
            offset: s.offsets[j].to_array(),
        })
        .collect();
    let exertion_joints = Exertion::ALL
        .iter()
        .filter_map(|e| e.joint(s).map(|j| (*e, s.names[j].clone())))
        .collect();
    Some(SkeletonInfo {
        topology: topology.to_string(),
        joints,
        exertion_joints,
    })
}
