//! Foot contacts, the support polygon and the zero-moment point (ZMP) implied by the motion.
//!
//! Without outside help the ground is the only thing that can push a body sideways, and its
//! force acts inside the support polygon (the hull of the feet on the floor). From the COM c and
//! its acceleration a, the point where the ground force would have to act for the body's
//! horizontal acceleration is p* = c_xz − a_xz · h / (a_y + g), h the COM's height over the
//! floor (the ZMP of a body whose angular momentum about its COM changes slowly). When p* lies
//! outside the support polygon no ground force explains the motion: the shortfall, expressed as
//! an acceleration k·dist(p*, polygon) with k = (a_y + g)/h, is what an external force supplies.
//! In flight (no foot down) every horizontal acceleration is unexplained.
//!
//! The feet come from the solved roles ([`crate::mocap::roles::solve`]) and the two lengths
//! involved are shares of the skeleton's leg length (hip to knee to ankle), so a child's body or
//! a file in other units is measured like an adult's.

use glam::{Vec2, Vec3};

use super::signal::quantile;
use crate::mocap::Clip;
use crate::mocap::kinematics::GlobalPoses;
use crate::mocap::names::{Role, Side};
use crate::mocap::roles::{self, RoleMap};

/// Standard gravity (m/s²).
pub const G: f32 = 9.81;
/// A foot is down when one of its points is within this share of the leg length of that
/// point's own floor: 8.2–8.6 cm on the adult CMU and LAFAN1 skeletons (solved legs of
/// 0.82–0.86 m), close to the fixed 9 cm it replaces (the height at which their ankles and toes
/// are still on the ground in stance); 5.5 cm on the Animated Drawings child (leg 0.55 m).
pub const CONTACT_HEIGHT_RATIO: f32 = 0.1;
/// Half the width of a foot as a share of the leg length: the support polygon is the hull of
/// the feet's centre lines grown by this much. From Winter's segment proportions (foot breadth
/// 0.055 H, hip-to-ankle 0.491 H of the body height H): 0.0275 / 0.491 = 0.056, about 5 cm on
/// an adult.
pub const FOOT_HALF_WIDTH_RATIO: f32 = 0.056;
/// Leg length (m) assumed when the roles show no leg (the adults of the shared captures).
const DEFAULT_LEG: f32 = 0.85;

/// The points of one foot: ankle (foot joint), toe joint and the End Sites of both, in order.
fn foot_chains(clip: &Clip, map: &RoleMap) -> Vec<Vec<(usize, Vec3)>> {
    let skel = &clip.skeleton;
    let roles = &map.roles;
    [Side::Left, Side::Right]
        .into_iter()
        .filter_map(|side| {
            let joints: Vec<usize> = (0..skel.len())
                .filter(|&j| roles[j].1 == side && matches!(roles[j].0, Role::Foot | Role::Toe))
                .collect();
            if joints.is_empty() {
                return None;
            }
            let mut pts: Vec<(usize, Vec3)> = joints.iter().map(|&j| (j, Vec3::ZERO)).collect();
            for &j in &joints {
                pts.extend(skel.end_sites.iter().filter(|(k, _)| *k == j).copied());
            }
            Some(pts)
        })
        .collect()
}

/// Foot points of one frame (world), per foot.
fn foot_points(chains: &[Vec<(usize, Vec3)>], poses: &GlobalPoses, f: usize) -> Vec<Vec<Vec3>> {
    chains
        .iter()
        .map(|c| {
            c.iter()
                .map(|&(j, o)| poses.position(f, j) + poses.orientation(f, j) * o)
                .collect()
        })
        .collect()
}

/// Unexplained horizontal acceleration (m/s², ≥ 0) per frame; see the module documentation.
/// `com` and `accel` are the (smoothed) COM and its acceleration. Skeletons whose feet the
/// roles do not reveal give |a_xz| (no support known).
pub fn unexplained_acceleration(
    clip: &Clip,
    poses: &GlobalPoses,
    com: &[Vec3],
    accel: &[Vec3],
) -> Vec<f32> {
    let map = roles::solve(&clip.skeleton);
    let leg = map.leg_length(&clip.skeleton).unwrap_or(DEFAULT_LEG);
    let (contact, half_width) = (CONTACT_HEIGHT_RATIO * leg, FOOT_HALF_WIDTH_RATIO * leg);
    let chains = foot_chains(clip, &map);
    let frames = poses.frames();
    let pts: Vec<Vec<Vec<Vec3>>> = (0..frames)
        .map(|f| foot_points(&chains, poses, f))
        .collect();
    // Each foot point has its own floor level (an ankle joint stays ~8 cm up when the foot is
    // flat; a toe tip touches): its height's 5th percentile over the clip.
    let floors: Vec<Vec<f32>> = chains
        .iter()
        .enumerate()
        .map(|(i, c)| {
            (0..c.len())
                .map(|k| quantile(&pts.iter().map(|p| p[i][k].y).collect::<Vec<_>>(), 0.05))
                .collect()
        })
        .collect();
    let floor = floors.iter().flatten().copied().fold(f32::MAX, f32::min);
    (0..frames)
        .map(|f| {
            let a = accel[f];
            let ah = Vec2::new(a.x, a.z);
            let down: Vec<Vec2> = pts[f]
                .iter()
                .zip(&floors)
                .filter(|(foot, fl)| foot.iter().zip(fl.iter()).any(|(p, y)| p.y < y + contact))
                .flat_map(|(foot, _)| foot.iter())
                .map(|p| Vec2::new(p.x, p.z))
                .collect();
            if down.is_empty() || !floor.is_finite() {
                return ah.length();
            }
            let h = (com[f].y - floor).max(0.35 * leg);
            let k = (a.y + G).max(1.0) / h;
            let zmp = Vec2::new(com[f].x, com[f].z) - ah / k;
            k * (distance_to_hull(zmp, &down) - half_width).max(0.0)
        })
        .collect()
}

/// Distance from `p` to the convex hull of `pts` (0 inside).
pub fn distance_to_hull(p: Vec2, pts: &[Vec2]) -> f32 {
    let hull = convex_hull(pts);
    match hull.len() {
        0 => f32::INFINITY,
        1 => p.distance(hull[0]),
        _ => {
            let n = hull.len();
            let inside = n >= 3
                && (0..n).all(|i| (hull[(i + 1) % n] - hull[i]).perp_dot(p - hull[i]) >= 0.0);
            if inside {
                return 0.0;
            }
            (0..n)
                .map(|i| segment_distance(p, hull[i], hull[(i + 1) % n]))
                .fold(f32::INFINITY, f32::min)
        }
    }
}

fn segment_distance(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let ab = b - a;
    let t = if ab.length_squared() > 0.0 {
        ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    p.distance(a + ab * t)
}

/// Convex hull, counter-clockwise (Andrew's monotone chain); collinear points dropped.
pub fn convex_hull(pts: &[Vec2]) -> Vec<Vec2> {
    let mut v: Vec<Vec2> = pts.iter().copied().filter(|p| p.is_finite()).collect();
    v.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    v.dedup();
    if v.len() < 3 {
        return v;
    }
    let cross = |o: Vec2, a: Vec2, b: Vec2| (a - o).perp_dot(b - o);
    let mut hull: Vec<Vec2> = Vec::with_capacity(v.len() * 2);
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Vec2>> = if pass == 0 {
            Box::new(v.iter())
        } else {
            Box::new(v.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_and_distance() {
        let sq = [Vec2::ZERO, Vec2::X, Vec2::ONE, Vec2::Y, Vec2::splat(0.5)];
        let h = convex_hull(&sq);
        assert_eq!(h.len(), 4, "{h:?}");
        assert_eq!(distance_to_hull(Vec2::splat(0.5), &sq), 0.0);
        assert!((distance_to_hull(Vec2::new(2.0, 0.5), &sq) - 1.0).abs() < 1e-6);
        assert!((distance_to_hull(Vec2::new(0.5, 3.0), &[Vec2::ZERO, Vec2::X]) - 3.0).abs() < 1e-6);
        assert!((distance_to_hull(Vec2::new(3.0, 4.0), &[Vec2::ZERO]) - 5.0).abs() < 1e-6);
    }
}
