//! The online motion type: [`window_features`] of a short window of poses, computed cheaply
//! enough to run on every push (1 s of a 43-joint skeleton at 120 Hz in a few tens of µs).
//!
//! Only what [`super::motion::classify_features`] decides on is computed: forward kinematics of
//! the pelvis and the legs only (not the arms nor the heading), and the skeleton's roles and leg
//! length solved once per skeleton: by the caller, who keeps a [`WindowBody`]
//! ([`window_features_with`]; the engine's per-session rig does), or else in a small per-thread
//! cache keyed by the skeleton's `Arc` (which misses when more skeletons than it holds take
//! turns, as thousands of sessions' scaled copies do).
//! The decision features equal those of [`super::motion::features`]; arm swing and root bob,
//! which do not decide, are NaN.

use std::cell::RefCell;
use std::ops::Range;
use std::sync::{Arc, Weak};

use glam::{Vec2, Vec3};

use super::motion::MotionFeatures;
use super::signal::quantile;
use crate::mocap::lanes::{LANES, Vec3Lanes};
use crate::mocap::names::{Role, Side};
use crate::mocap::{Clip, Skeleton, kinematics, roles};

/// What the online classifier needs of a skeleton, solved once per skeleton
/// ([`WindowBody::of`]: the joint roles, a few tens of µs).
#[derive(Clone, Debug, PartialEq)]
pub struct WindowBody {
    pelvis: usize,
    /// Leg length (m) of the solved roles; `None` when no leg is found.
    leg: Option<f32>,
    /// Joints whose global pose is needed, with their ancestors, in increasing order (parents
    /// come before children in a [`Skeleton`]).
    joints: Vec<usize>,
    /// Points of each foot (`[left, right]`): joint and offset in its frame (zero for the joint
    /// itself, else an End Site).
    feet: [Vec<(usize, Vec3)>; 2],
}

impl WindowBody {
    pub fn of(skel: &Skeleton) -> Self {
        let map = roles::solve(skel);
        let side = |s: Side| -> Vec<(usize, Vec3)> {
            let js = (0..skel.len()).filter(|&j| {
                map.roles[j].1 == s && matches!(map.roles[j].0, Role::Foot | Role::Toe)
            });
            js.flat_map(|j| {
                std::iter::once((j, Vec3::ZERO))
                    .chain(skel.end_sites.iter().filter(move |(k, _)| *k == j).copied())
            })
            .collect()
        };
        let feet = [side(Side::Left), side(Side::Right)];
        let needed = feet.iter().flatten().map(|&(j, _)| j).chain([map.pelvis]);
        WindowBody {
            pelvis: map.pelvis,
            leg: map.leg_length(skel),
            joints: kinematics::with_ancestors(skel, needed),
            feet,
        }
    }
}

thread_local! {
    /// The bodies of the skeletons seen last on this thread (a `Weak` keeps the address from
    /// being reused by another skeleton while the entry lives).
    static BODIES: RefCell<Vec<(Weak<Skeleton>, Arc<WindowBody>)>> = const { RefCell::new(Vec::new()) };
}

/// Skeletons remembered per thread.
const CACHED: usize = 8;

fn body(skel: &Arc<Skeleton>) -> Arc<WindowBody> {
    BODIES.with(|cache| {
        let mut cache = cache.borrow_mut();
        if let Some((_, b)) = cache.iter().find(|(w, _)| w.as_ptr() == Arc::as_ptr(skel)) {
            return b.clone();
        }
        let b = Arc::new(WindowBody::of(skel));
        cache.retain(|(w, _)| w.strong_count() > 0);
        if cache.len() >= CACHED {
            cache.remove(0);
        }
        cache.push((Arc::downgrade(skel), b.clone()));
        b
    })
}

/// Pelvis positions and each foot's lowest point (m) per frame, from the needed joints only,
/// read in the lanes they are posed in ([`kinematics::poses_visit`]).
fn track(clip: &Clip, frames: Range<usize>, body: &WindowBody) -> (Vec<Vec3>, [Vec<f32>; 2]) {
    let refs: Vec<kinematics::FrameRef> =
        frames.map(|f| kinematics::FrameRef::of(clip, f)).collect();
    let mut pelvis = Vec::with_capacity(refs.len());
    let mut feet = [Vec::new(), Vec::new()];
    // Every foot point's height in the chunk's lanes, in the order of `body.feet`.
    let mut heights: [Vec<[f32; LANES]>; 2] = [
        vec![[0.0; LANES]; body.feet[0].len()],
        vec![[0.0; LANES]; body.feet[1].len()],
    ];
    let Some(&last) = body.joints.last() else {
        return (pelvis, feet);
    };
    kinematics::poses_visit(
        &clip.skeleton,
        &refs,
        body.joints.iter().copied(),
        |_, used, j, p, r| {
            if j == body.pelvis {
                pelvis.extend((0..used).map(|k| p.get(k)));
            }
            for (pts, h) in body.feet.iter().zip(heights.iter_mut()) {
                for (&(fj, o), h) in pts.iter().zip(h.iter_mut()) {
                    if fj == j {
                        let d = r.rotate(&Vec3Lanes::splat(o));
                        for k in 0..LANES {
                            h[k] = p.y[k] + d.y[k];
                        }
                    }
                }
            }
            if j == last {
                for (out, h) in feet.iter_mut().zip(&heights) {
                    if !h.is_empty() {
                        out.extend(
                            (0..used).map(|k| h.iter().map(|h| h[k]).fold(f32::MAX, f32::min)),
                        );
                    }
                }
            }
        },
    );
    (pelvis, feet)
}

/// The decision features of a window of poses (metres; any frame rate), as
/// [`super::motion::features`] computes them; `arm_swing_deg` and `root_bob` are NaN. Windows
/// shorter than 3 frames give zeros.
pub fn window_features(window: &Clip) -> MotionFeatures {
    window_features_in(window, 0..window.frames())
}

/// [`window_features`] of frames `frames` of `clip`, read in place.
pub fn window_features_in(clip: &Clip, frames: Range<usize>) -> MotionFeatures {
    window_features_with(&body(&clip.skeleton), clip, frames)
}

/// [`window_features_in`] with the skeleton's [`WindowBody`] already solved (it must be of
/// `clip`'s skeleton, or a copy of it scaled).
pub fn window_features_with(
    body: &WindowBody,
    clip: &Clip,
    frames: Range<usize>,
) -> MotionFeatures {
    let (pelvis, feet) = track(clip, frames, body);
    let root_y: Vec<f32> = pelvis.iter().map(|p| p.y).collect();
    let leg = body
        .leg
        .unwrap_or_else(|| 0.5 * quantile(&root_y, 0.5).max(1e-3))
        .max(1e-3);
    let mut out = MotionFeatures {
        arm_swing_deg: f32::NAN,
        root_bob: f32::NAN,
        ..MotionFeatures::zeros(leg)
    };
    if pelvis.len() < 3 {
        return out;
    }
    let dt = clip.frame_time;
    out.root_rise = (quantile(&root_y, 0.99) - quantile(&root_y, 0.5)) / leg;
    let speeds: Vec<f32> = pelvis
        .windows(2)
        .map(|p| Vec2::new(p[1].x - p[0].x, p[1].z - p[0].z).length() / dt)
        .collect();
    out.speed = quantile(&speeds, 0.5) / leg;
    out.froude = out.speed * out.speed * leg / super::support::G;
    let c = super::gait::contacts(&feet, &root_y, dt, leg);
    out.flight = c.flight;
    out.double_support = c.double_support;
    out.longest_flight_s = c.longest_flight_s;
    out.flights = c.flights;
    out.flight_accel = c.flight_accel;
    out
}
