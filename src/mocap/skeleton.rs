//! The joint hierarchy of a clip: names, parents in depth-first order, offsets.

use glam::Vec3;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// One BVH channel: a translation or a rotation about one axis of the joint's local frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Channel {
    Xposition,
    Yposition,
    Zposition,
    Xrotation,
    Yrotation,
    Zrotation,
}

impl Channel {
    /// Parses a channel name as BVH spells it (case-insensitive).
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s.to_ascii_lowercase().as_str() {
            "xposition" => Self::Xposition,
            "yposition" => Self::Yposition,
            "zposition" => Self::Zposition,
            "xrotation" => Self::Xrotation,
            "yrotation" => Self::Yrotation,
            "zrotation" => Self::Zrotation,
            _ => return None,
        })
    }

    /// The name BVH writes for this channel.
    pub fn name(self) -> &'static str {
        match self {
            Self::Xposition => "Xposition",
            Self::Yposition => "Yposition",
            Self::Zposition => "Zposition",
            Self::Xrotation => "Xrotation",
            Self::Yrotation => "Yrotation",
            Self::Zrotation => "Zrotation",
        }
    }

    /// True for the three position channels.
    pub fn is_position(self) -> bool {
        matches!(self, Self::Xposition | Self::Yposition | Self::Zposition)
    }

    /// The unit axis of this channel (0 = x, 1 = y, 2 = z).
    pub fn axis(self) -> usize {
        match self {
            Self::Xposition | Self::Xrotation => 0,
            Self::Yposition | Self::Yrotation => 1,
            Self::Zposition | Self::Zrotation => 2,
        }
    }
}

/// A skeleton: joints in depth-first order, so a joint's parent always comes before it and
/// forward kinematics is one pass over the arrays.
///
/// Offsets are in the clip's units (metres once the clip is scaled). `channels` records the
/// layout the source file used, so a clip can be written back the way it was read.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Skeleton {
    pub names: Vec<String>,
    /// `parents[i] < i` for every joint but the root (index 0), whose parent is `None`.
    pub parents: Vec<Option<usize>>,
    /// Offset of each joint from its parent, in the parent's frame (rest pose).
    pub offsets: Vec<Vec3>,
    /// `End Site` offsets: (joint, offset from that joint).
    pub end_sites: Vec<(usize, Vec3)>,
    /// Channels per joint, in file order.
    pub channels: Vec<Vec<Channel>>,
    /// Local rotations of a standing reference pose, when the rest pose (all rotations
    /// identity) is not one: some exporters lay every bone along its local X axis, so the
    /// offsets alone draw a line, not a body. Roles and retargeting read the body from this
    /// pose; the motion itself is unchanged.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<Vec<glam::Quat>>,
}

impl Skeleton {
    /// A two-joint skeleton for unit tests: a root "hip" and a "leg" 0.9 m below it, no End
    /// Site.
    #[cfg(test)]
    pub(crate) fn hip_and_leg() -> Self {
        Self {
            names: vec!["hip".into(), "leg".into()],
            parents: vec![None, Some(0)],
            offsets: vec![glam::Vec3::ZERO, glam::Vec3::new(0.0, -0.9, 0.0)],
            end_sites: vec![],
            channels: vec![vec![], vec![]],
            reference: None,
        }
    }

    /// Number of joints.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// True when there are no joints (never the case for a parsed file).
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// Index of the joint with this exact name.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Whether joint `j` hangs below joint `of` (a child of it, or of its children; not `of`
    /// itself).
    pub fn is_below(&self, j: usize, of: usize) -> bool {
        is_below(&self.parents, j, of)
    }

    /// Depth of every joint in the hierarchy (root = 0).
    pub fn depths(&self) -> Vec<u32> {
        let mut d = vec![0u32; self.len()];
        for i in 0..self.len() {
            if let Some(p) = self.parents[i] {
                d[i] = d[p] + 1;
            }
        }
        d
    }

    /// Children of every joint.
    pub fn children(&self) -> Vec<Vec<usize>> {
        let mut c = vec![Vec::new(); self.len()];
        for i in 0..self.len() {
            if let Some(p) = self.parents[i] {
                c[p].push(i);
            }
        }
        c
    }

    /// Total number of channels of a frame.
    pub fn channel_count(&self) -> usize {
        self.channels.iter().map(Vec::len).sum()
    }

    /// True when some joint other than the root carries position channels, so a frame's
    /// local translations differ from the rest offsets.
    pub fn has_joint_translations(&self) -> bool {
        self.channels
            .iter()
            .skip(1)
            .any(|c| c.iter().any(|ch| ch.is_position()))
    }

    /// The topology identity of this skeleton: a hash of joint names and parents only.
    /// Clips of different subjects (other bone lengths) with the same hierarchy share it.
    pub fn topology_id(&self) -> String {
        let mut h = Sha256::new();
        for (name, parent) in self.names.iter().zip(&self.parents) {
            h.update(name.as_bytes());
            h.update([0]);
            h.update(parent.map_or(-1i64, |p| p as i64).to_le_bytes());
        }
        hex::encode(&h.finalize()[..8])
    }

    /// Multiplies every offset by `s` (a unit change).
    pub fn scale(&mut self, s: f32) {
        for o in &mut self.offsets {
            *o *= s;
        }
        for (_, o) in &mut self.end_sites {
            *o *= s;
        }
    }

    /// Length of the bone from each joint's parent to the joint (0 for the root).
    pub fn bone_lengths(&self) -> Vec<f32> {
        (0..self.len())
            .map(|i| {
                if self.parents[i].is_some() {
                    self.offsets[i].length()
                } else {
                    0.0
                }
            })
            .collect()
    }
}

/// Whether joint `j` hangs below joint `of` in the hierarchy `parents` ([`Skeleton::is_below`]).
pub fn is_below(parents: &[Option<usize>], mut j: usize, of: usize) -> bool {
    while let Some(p) = parents[j] {
        if p == of {
            return true;
        }
        j = p;
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chain() -> Skeleton {
        Skeleton {
            names: vec!["a".into(), "b".into(), "c".into()],
            parents: vec![None, Some(0), Some(1)],
            offsets: vec![Vec3::ZERO, Vec3::Y, Vec3::X * 2.0],
            end_sites: vec![],
            channels: vec![vec![Channel::Xrotation]; 3],
            reference: None,
        }
    }

    #[test]
    fn depths_and_children_follow_parents() {
        let s = chain();
        assert_eq!(s.depths(), vec![0, 1, 2]);
        assert_eq!(s.children(), vec![vec![1], vec![2], vec![]]);
        assert_eq!(s.bone_lengths(), vec![0.0, 1.0, 2.0]);
    }

    #[test]
    fn topology_ignores_offsets_but_not_names() {
        let a = chain();
        let mut b = chain();
        b.scale(3.0);
        assert_eq!(a.topology_id(), b.topology_id());
        b.names[2] = "d".into();
        assert_ne!(a.topology_id(), b.topology_id());
    }
}
