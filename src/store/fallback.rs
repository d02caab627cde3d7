//! What ingest asks when the manifest does not say: the clip's motion type and its pushes.
//!
//! [`Detector`] is the seam. The real implementation is the analysis module (motion type from arm
//! rotation range and root height, pushes from the COM's second derivative, section IV and VI.B
//! of the paper). TEMPORARY: until `analysis` lands on main, [`PathFallback`] stands in — motion
//! type from words in the file's path, and no push detection at all (unlabelled clips get no
//! events). Everything it decides is stored as *detected*, never as labelled.

use std::path::Path;

use glam::Vec3;

use crate::labels::{Direction, Exertion, MotionType, Strength};
use crate::mocap::Clip;
use crate::physics::body::BodyModel;

/// A push found in an unlabelled clip.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectedPush {
    /// Frame of the clip (after skipped frames) where the push lands.
    pub frame: usize,
    pub exertion: Exertion,
    pub strength: Strength,
    pub direction: Direction,
    /// Estimated force (N, heading frame), its duration (s) and impulse (N·s).
    pub force: Vec3,
    pub duration: f32,
    pub impulse: f32,
    /// Detector confidence (larger is surer), stored with the event.
    pub score: f32,
}

/// Fills in what a manifest leaves out. Pure: called on rayon threads.
pub trait Detector: Send + Sync {
    /// The clip's motion type. `path` is the file it came from.
    fn motion_type(&self, clip: &Clip, path: &Path) -> MotionType;
    /// Pushes in a clip the manifest labels none for (clip in metres, seconds).
    fn perturbations(&self, clip: &Clip, body: &BodyModel, motion: MotionType)
    -> Vec<DetectedPush>;
}

/// TEMPORARY stand-in for the analysis detector (see the module doc).
#[derive(Clone, Copy, Debug, Default)]
pub struct PathFallback;

impl Detector for PathFallback {
    fn motion_type(&self, _clip: &Clip, path: &Path) -> MotionType {
        motion_from_path(path).unwrap_or(MotionType::Walk)
    }

    fn perturbations(&self, _: &Clip, _: &BodyModel, _: MotionType) -> Vec<DetectedPush> {
        Vec::new()
    }
}

/// The motion type named by the path: the file name's words first (`..._run2.bvh`,
/// `jumps1_...`), then the parent folders (`cmu/walk/`). "jog" counts as run.
pub fn motion_from_path(path: &Path) -> Option<MotionType> {
    let word = |s: &str| -> Option<MotionType> {
        let s = s.to_ascii_lowercase();
        let mut found = None;
        for w in s.split(|c: char| !c.is_ascii_alphabetic()) {
            found = match w {
                "jump" | "jumps" => Some(MotionType::Jump),
                "run" | "runs" | "jog" => Some(MotionType::Run),
                "walk" | "walks" => Some(MotionType::Walk),
                _ => found,
            };
        }
        found
    };
    let stem = path.file_name()?.to_str()?;
    word(stem).or_else(|| {
        path.parent()?
            .ancestors()
            .filter_map(|a| a.file_name()?.to_str())
            .find_map(word)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn motion_words_in_names_then_folders() {
        let m = |p: &str| motion_from_path(Path::new(p));
        assert_eq!(m("cmu/walk/07_01.bvh"), Some(MotionType::Walk));
        assert_eq!(
            m("x/segments/jumps1_subject2_scissor.bvh"),
            Some(MotionType::Jump)
        );
        assert_eq!(
            m("a/pushAndStumble1_subject2_jog.bvh"),
            Some(MotionType::Run)
        );
        assert_eq!(
            m("a/multipleActions1_subject1_run2.bvh"),
            Some(MotionType::Run)
        );
        assert_eq!(m("a/b/push1_subject2.bvh"), None);
    }
}
