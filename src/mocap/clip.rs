//! A clip: a skeleton and its frames, stored as struct-of-arrays.

use std::sync::Arc;

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use super::skeleton::Skeleton;

/// How to convert a file's length unit to metres.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scale {
    /// Estimate from the poses (see [`estimate_scale`]).
    #[default]
    Auto,
    /// Multiply every length by this factor (0.01 for centimetres).
    Fixed(f32),
}

/// Options applied when a parsed file becomes a [`Clip`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LoadOptions {
    /// Unit conversion to metres.
    #[serde(default)]
    pub scale: Scale,
    /// Frame rate (Hz) to use instead of the file's `Frame Time` (files that state it wrongly).
    #[serde(default)]
    pub fps: Option<f32>,
    /// Number of leading frames to drop (1 for files that start with an added T-pose).
    #[serde(default)]
    pub skip_frames: usize,
    /// The file's up axis; the clip is converted to Y-up at load (see [`super::up`]).
    #[serde(default)]
    pub up: super::up::UpAxis,
}

/// A motion: skeleton plus frames. Lengths in metres once scaled, times in seconds.
///
/// Frames are stored struct-of-arrays: `root_translation[f]` and
/// `rotations[f * joints + j]` (local rotation of joint `j` relative to its parent).
/// `translations`, when present, holds every joint's local translation per frame (files that
/// give position channels to non-root joints); otherwise a joint sits at its rest offset.
#[derive(Clone, Debug)]
pub struct Clip {
    pub skeleton: Arc<Skeleton>,
    /// Seconds between frames.
    pub frame_time: f32,
    pub root_translation: Vec<Vec3>,
    pub rotations: Vec<Quat>,
    pub translations: Option<Vec<Vec3>>,
}

impl Clip {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.root_translation.len()
    }

    /// Number of joints.
    pub fn joints(&self) -> usize {
        self.skeleton.len()
    }

    /// Frames per second.
    pub fn fps(&self) -> f32 {
        1.0 / self.frame_time
    }

    /// Duration in seconds (time of the last frame).
    pub fn duration(&self) -> f32 {
        self.frames().saturating_sub(1) as f32 * self.frame_time
    }

    /// Local rotations of one frame.
    pub fn frame_rotations(&self, f: usize) -> &[Quat] {
        let j = self.joints();
        &self.rotations[f * j..(f + 1) * j]
    }

    /// Local translation of joint `j` at frame `f` (root: the root translation).
    pub fn local_translation(&self, f: usize, j: usize) -> Vec3 {
        if j == 0 {
            return self.root_translation[f];
        }
        match &self.translations {
            Some(t) => t[f * self.joints() + j],
            None => self.skeleton.offsets[j],
        }
    }

    /// Converts lengths by a factor (skeleton offsets, root and joint translations).
    pub fn scale(&mut self, s: f32) {
        Arc::make_mut(&mut self.skeleton).scale(s);
        self.root_translation.iter_mut().for_each(|t| *t *= s);
        if let Some(t) = &mut self.translations {
            t.iter_mut().for_each(|v| *v *= s);
        }
    }

    /// Drops the first `n` frames.
    pub fn skip_frames(&mut self, n: usize) {
        let n = n.min(self.frames());
        let j = self.joints();
        self.root_translation.drain(..n);
        self.rotations.drain(..n * j);
        if let Some(t) = &mut self.translations {
            t.drain(..n * j);
        }
    }

    /// A copy holding frames `[start, end)`.
    pub fn slice(&self, start: usize, end: usize) -> Clip {
        let end = end.min(self.frames());
        let start = start.min(end);
        let j = self.joints();
        Clip {
            skeleton: self.skeleton.clone(),
            frame_time: self.frame_time,
            root_translation: self.root_translation[start..end].to_vec(),
            rotations: self.rotations[start * j..end * j].to_vec(),
            translations: self
                .translations
                .as_ref()
                .map(|t| t[start * j..end * j].to_vec()),
        }
    }

    /// Applies load options: frame rate, skipped frames, the up axis (to Y-up), then the unit
    /// scale. Returns the scale factor used.
    pub fn apply(&mut self, opts: &LoadOptions) -> f32 {
        if let Some(fps) = opts.fps.filter(|f| f.is_finite() && *f > 0.0) {
            self.frame_time = 1.0 / fps;
        }
        if opts.skip_frames > 0 && opts.skip_frames < self.frames() {
            self.skip_frames(opts.skip_frames);
        }
        super::up::make_y_up(self, opts.up);
        super::roles::ensure_reference(self);
        let s = match opts.scale {
            Scale::Fixed(s) => s,
            Scale::Auto => estimate_scale(self).factor,
        };
        self.scale(s);
        s
    }

    /// True when frame 0 looks like an added rest pose: at least 40 % of the non-root joints sit
    /// within 1° of identity in frame 0, at least 3 joints jump by more than [`REST_JUMP_DEG`]
    /// from frame 0 to frame 1, and two thirds of those jumping joints start within
    /// [`REST_JUMP_DEG`] of identity. CMU's Daz-style conversions start so (arms out, then the
    /// arms drop by ~20° in one frame at 120 Hz); their T-pose frame is not exactly identity
    /// everywhere (fingers at up to 10°, thighs at 2–4°, a shin at 10° in subject 8), which is
    /// why not every joint is required to be at identity. A capture that starts in motion has
    /// few joints at identity and changes little from one frame to the next.
    pub fn starts_with_rest_pose(&self) -> bool {
        if self.frames() < 2 || self.joints() < 2 {
            return false;
        }
        use super::kinematics::quat_angle;
        let (f0, f1) = (self.frame_rotations(0), self.frame_rotations(1));
        let jump = REST_JUMP_DEG.to_radians();
        let near = |q: Quat, deg: f32| quat_angle(Quat::IDENTITY, q) < deg.to_radians();
        let others = self.joints() - 1;
        let at_identity = (1..self.joints()).filter(|&j| near(f0[j], 1.0)).count();
        let moving: Vec<usize> = (1..self.joints())
            .filter(|&j| quat_angle(f0[j], f1[j]) > jump)
            .collect();
        let from_rest = moving
            .iter()
            .filter(|&&j| near(f0[j], REST_JUMP_DEG))
            .count();
        at_identity * 5 >= others * 2 && moving.len() >= 3 && from_rest * 3 >= moving.len() * 2
    }
}

/// Rotation change (deg) between frames 0 and 1 that marks a joint as jumping out of an added
/// rest pose (at 120 Hz a limb turns well under 1° per frame; at 30 fps a few degrees).
pub const REST_JUMP_DEG: f32 = 5.0;

/// Known length units and their factor to metres: metres, centimetres, millimetres, inches,
/// and CMU's ASF unit (lengths in the ASF files are inches × 0.45, so one unit is
/// 0.0254 / 0.45 m).
pub const KNOWN_UNITS: [(&str, f32); 5] = [
    ("m", 1.0),
    ("cm", 0.01),
    ("mm", 0.001),
    ("in", 0.0254),
    ("cmu-asf", 0.0254 / 0.45),
];

/// A unit estimate: the factor to metres, the unit's name (or "fitted") and the body height the
/// factor gives.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ScaleEstimate {
    pub factor: f32,
    pub unit: &'static str,
    pub height_m: f32,
}

/// Typical span, in metres, from the lowest to the highest joint of an upright adult in motion
/// (toe to head joint, so a little less than the body height).
const TYPICAL_SPAN_M: f32 = 1.6;
/// Spans (m) a human body in motion can have: a small child (~0.9 m tall, span ~0.75 m) to a
/// tall adult (~2.05 m, span ~1.9 m).
const PLAUSIBLE_SPAN_M: (f32, f32) = (0.75, 1.9);

/// Estimates the factor from file units to metres (the clip must be Y-up already).
///
/// The rest pose cannot be trusted (some exporters lay every bone along one axis), so the
/// estimate uses the poses themselves: the vertical span of the joints (highest minus lowest)
/// per frame, at the 90th percentile over the clip so crouches and jumps do not pull it down.
/// Height alone cannot pick a unit — a child of 1.1 m in inches spans about as many units as
/// an adult in CMU's ASF units would at 2.1 m — so of the [`KNOWN_UNITS`] the ones that give a
/// plausible span (`PLAUSIBLE_SPAN_M`, children included) are kept, and of those the one
/// nearest (in ratio) to `TYPICAL_SPAN_M`; inches and ASF units differ by 2.2×, so only a
/// toddler of 0.75–0.86 m span in inches is ambiguous (it would read as a tall adult in ASF
/// units, and does).
/// When no unit is plausible the factor is fitted to give exactly the typical span.
pub fn estimate_scale(clip: &Clip) -> ScaleEstimate {
    let span = vertical_span_p90(clip);
    if !(span.is_finite() && span > 0.0) {
        return ScaleEstimate {
            factor: 1.0,
            unit: "m",
            height_m: span,
        };
    }
    let (lo, hi) = PLAUSIBLE_SPAN_M;
    let best = KNOWN_UNITS
        .iter()
        .filter(|&&(_, f)| (lo..=hi).contains(&(span * f)))
        .map(|&(u, f)| (u, f, (span * f / TYPICAL_SPAN_M).ln().abs()))
        .min_by(|a, b| a.2.total_cmp(&b.2));
    let (unit, factor) = match best {
        Some((u, f, _)) => (u, f),
        None => ("fitted", TYPICAL_SPAN_M / span),
    };
    ScaleEstimate {
        factor,
        unit,
        height_m: span * factor / TYPICAL_SPAN_M * 1.75,
    }
}

fn vertical_span_p90(clip: &Clip) -> f32 {
    let n = clip.frames();
    if n == 0 {
        return 0.0;
    }
    let step = (n / 200).max(1);
    let mut spans: Vec<f32> = (0..n)
        .step_by(step)
        .map(|f| {
            let p = super::kinematics::frame_positions(clip, f);
            let (lo, hi) = p.iter().fold((f32::MAX, f32::MIN), |(lo, hi), v| {
                (lo.min(v.y), hi.max(v.y))
            });
            hi - lo
        })
        .filter(|s| s.is_finite())
        .collect();
    if spans.is_empty() {
        return 0.0;
    }
    spans.sort_by(f32::total_cmp);
    spans[(spans.len() * 9 / 10).min(spans.len() - 1)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mocap::skeleton::Channel;

    /// A chain of `n` joints, two frames with the given rotation angles (rad, about X).
    fn chain(n: usize, f0: &[f32], f1: &[f32]) -> Clip {
        let skel = Skeleton {
            names: (0..n).map(|i| format!("j{i}")).collect(),
            parents: (0..n).map(|i| i.checked_sub(1)).collect(),
            offsets: vec![Vec3::Y; n],
            end_sites: vec![],
            channels: vec![vec![Channel::Xrotation]; n],
            reference: None,
        };
        let rot = |a: &[f32]| {
            a.iter()
                .map(|&x| Quat::from_rotation_x(x))
                .collect::<Vec<_>>()
        };
        Clip {
            skeleton: Arc::new(skel),
            frame_time: 1.0 / 120.0,
            root_translation: vec![Vec3::ZERO; 2],
            rotations: [rot(f0), rot(f1)].concat(),
            translations: None,
        }
    }

    #[test]
    fn rest_pose_needs_identity_then_a_jump() {
        let r = 0.4; // 23°, like CMU's arms dropping from the T-pose
        // Identity frame, then most joints jump: a rest pose, even with one joint left bent.
        assert!(
            chain(6, &[0.0, 0.0, 0.0, 0.0, 0.0, 0.2], &[0.0, r, r, r, r, 0.2])
                .starts_with_rest_pose()
        );
        // A capture that starts in motion: bent joints that barely move.
        assert!(
            !chain(6, &[0.0, r, r, r, r, r], &[0.0, r, r, r, r, r + 0.01]).starts_with_rest_pose()
        );
        // Jumping joints that did not start at identity: no rest pose.
        assert!(
            !chain(
                6,
                &[0.0, 0.5, 0.5, 0.5, 0.0, 0.0],
                &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            )
            .starts_with_rest_pose()
        );
        assert!(!chain(6, &[0.0; 6], &[0.0; 6]).starts_with_rest_pose());
    }
}
