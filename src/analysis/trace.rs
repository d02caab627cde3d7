//! What the viewer's plots and `recoil render` draw for a stretch of motion: each massive
//! joint's angular momentum in the heading frame at the paper's 1/6 s samples, and the
//! whole-body centre of mass per frame. Pure: a clip and a body in, values out.

use glam::Vec3;
use serde::Serialize;

use crate::mocap::Clip;
use crate::mocap::kinematics::{GlobalPoses, forward_kinematics, headings};
use crate::physics::body::BodyModel;
use crate::physics::momentum::{SAMPLE_INTERVAL, sampled_momenta};

/// The plotted quantities of one clip.
#[derive(Clone, Debug, Serialize)]
pub struct Trace {
    /// Seconds between momentum samples (1/6 s).
    pub interval: f32,
    /// Names of the joints plotted (those whose segment has mass), in skeleton order.
    pub joints: Vec<String>,
    /// `momentum[s][k]`: heading-frame angular momentum of joint `joints[k]` at sample `s`,
    /// kg·m²/s, as `[x, y, z]` (+Z forward, +X left, Y up).
    pub momentum: Vec<Vec<[f32; 3]>>,
    /// Seconds between COM points (the clip's frame time).
    pub frame_time: f32,
    /// Whole-body centre of mass at every frame, metres, world frame.
    pub com: Vec<[f32; 3]>,
    /// The heading (yaw about +Y, radians; heading frame = world rotated by it) at every frame,
    /// as the server computes it to read heading-frame forces.
    pub yaw: Vec<f32>,
}

/// The trace of `clip` for `body` (built for the clip's skeleton).
pub fn trace(body: &BodyModel, clip: &Clip) -> Trace {
    let massive: Vec<usize> = body.massive_joints().collect();
    let g = forward_kinematics(clip);
    let duration = clip.duration();
    let max = (duration / SAMPLE_INTERVAL).floor() as usize + 1;
    let momentum = if clip.frames() >= 2 {
        let samples = sampled_momenta(body, clip, 0.0, SAMPLE_INTERVAL, max);
        (0..samples.len())
            .map(|s| {
                let v = samples.sample(s);
                massive.iter().map(|&j| v[j].to_array()).collect()
            })
            .collect()
    } else {
        Vec::new()
    };
    Trace {
        interval: SAMPLE_INTERVAL,
        joints: massive
            .iter()
            .map(|&j| clip.skeleton.names[j].clone())
            .collect(),
        momentum,
        frame_time: clip.frame_time,
        com: com_path(body, &g).iter().map(|c| c.to_array()).collect(),
        yaw: headings(&clip.skeleton, &g).iter().map(|h| h.yaw).collect(),
    }
}

/// The whole-body centre of mass at every frame of global poses.
pub fn com_path(body: &BodyModel, g: &GlobalPoses) -> Vec<Vec3> {
    let n = g.joints;
    (0..g.frames())
        .map(|f| {
            body.com(
                &g.positions[f * n..(f + 1) * n],
                &g.orientations[f * n..(f + 1) * n],
            )
        })
        .collect()
}

impl Trace {
    /// |L| of every plotted joint at sample `s`, kg·m²/s.
    pub fn magnitudes(&self, s: usize) -> Vec<f32> {
        self.momentum[s]
            .iter()
            .map(|v| Vec3::from_array(*v).length())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Quat;

    const BVH: &str = "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition \
        Zposition Zrotation Xrotation Yrotation\n JOINT Spine\n {\n  OFFSET 0 0.5 0\n  CHANNELS 3 \
        Zrotation Xrotation Yrotation\n  End Site\n  {\n   OFFSET 0 0.3 0\n  }\n }\n}\nMOTION\n\
        Frames: 2\nFrame Time: 0.0166667\n0 1 0 0 0 0 0 0 0\n0 1 0 0 0 0 0 0 0\n";

    #[test]
    fn a_still_body_has_no_momentum_and_a_fixed_com_and_a_turning_one_has_some() {
        let base = crate::mocap::bvh::parse_str(BVH).expect("a tiny BVH");
        let frames = 60;
        let still = Clip {
            root_translation: vec![Vec3::new(1.0, 1.0, 2.0); frames],
            rotations: vec![Quat::IDENTITY; frames * 2],
            frame_time: 1.0 / 60.0,
            ..base.clone()
        };
        let body = BodyModel::default_for(&still.skeleton);
        let t = trace(&body, &still);
        assert_eq!(t.com.len(), frames);
        assert!(t.com.windows(2).all(|w| w[0] == w[1]), "{:?}", &t.com[..2]);
        assert_eq!(t.momentum.len(), 6, "1 s at 1/6 s samples");
        let most = |t: &Trace| {
            (0..t.momentum.len())
                .flat_map(|s| t.magnitudes(s))
                .fold(0.0f32, f32::max)
        };
        assert!(most(&t) < 1e-6, "a still body has |L| {}", most(&t));
        // The spine swinging about X at 1 rad/s.
        let mut turning = still.clone();
        for f in 0..frames {
            turning.rotations[f * 2 + 1] = Quat::from_rotation_x(f as f32 / 60.0);
        }
        let t = trace(&body, &turning);
        if body.segments[1].mass > 0.0 {
            assert!(
                most(&t) > 1e-4,
                "a turning segment has momentum: {}",
                most(&t)
            );
        }
    }
}
