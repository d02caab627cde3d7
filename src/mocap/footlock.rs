//! Feet that stay planted: after retargeting, a foot that stands on the ground in the source
//! motion is held where it first touched down on the target, by turning the target's thigh
//! and shin (two-bone IK) and keeping the foot's own world orientation.
//!
//! Why it is needed: role-to-role retargeting copies bone orientations and the pelvis path, so a
//! target whose leg proportions differ from the source's (a longer shin, a shorter thigh) puts its
//! ankle somewhere else each frame and a planted foot skates. The source says when a foot is
//! planted ([`contacts`]: low and nearly still, both relative to the leg length); the target
//! says where (its ankle on the first planted frame). At the end of a contact the correction
//! fades out over a few frames so the foot lifts off without a jump.

use glam::{Quat, Vec3};

use super::Clip;
use super::kinematics;
use super::names::{Role, Side};
use super::roles::RoleMap;
use super::skeleton::Skeleton;

/// A foot is planted when its ankle is within this share of the leg length above the lowest
/// ankle height of the stretch (~5 cm on an adult)…
pub const CONTACT_SHARE: f32 = 0.06;
/// …and moves horizontally slower than this many leg lengths per second (~0.2 m/s on an adult;
/// a swing foot moves at 2–5 m/s).
pub const STILL_SPEED: f32 = 0.25;
/// Frames over which the hold is released after a contact ends.
pub const RELEASE_FRAMES: usize = 4;
/// Shortest swing (s) that [`debounced`] keeps where a motion's contacts are read for holding
/// feet (the push simulation, planting a layered reaction).
pub const MIN_SWING: f32 = 0.1;
/// Shortest stance (s) that [`debounced`] keeps there: a run's ankle is still for only two or
/// three frames of each stance at 30 Hz, which a 0.1 s shortest stance would drop.
pub const MIN_STANCE: f32 = 0.05;

/// Thigh, shin and foot joints of each leg (`[left, right]`) of solved roles.
pub fn legs(map: &RoleMap) -> Option<[[usize; 3]; 2]> {
    let leg = |s: Side| -> Option<[usize; 3]> {
        Some([
            map.find(Role::Thigh, s)?,
            map.find(Role::Shin, s)?,
            map.find(Role::Foot, s)?,
        ])
    };
    Some([leg(Side::Left)?, leg(Side::Right)?])
}

/// What a planted foot stands on: its ankle (the sole flat or the heel down), or its toe joint
/// (the heel lifted, the foot rolling over its ball, as in the push-off of every step and the
/// whole stance of a run).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pivot {
    Ankle,
    Toe,
}

/// The toe joint below each foot of `legs` (`[left, right]`), when the roles name one on both
/// sides.
pub fn toes(skel: &Skeleton, map: &RoleMap, legs: [[usize; 3]; 2]) -> Option<[usize; 2]> {
    let toe = |s: Side, foot: usize| map.find(Role::Toe, s).filter(|&t| skel.is_below(t, foot));
    Some([toe(Side::Left, legs[0][2])?, toe(Side::Right, legs[1][2])?])
}

/// Which feet are planted per frame, from the ankle positions (`[left, right]` per frame), the
/// frame spacing (s) and the leg length (m).
pub fn contacts(ankles: &[[Vec3; 2]], dt: f32, leg: f32) -> Vec<[bool; 2]> {
    let mut out = vec![[false; 2]; ankles.len()];
    for side in 0..2 {
        let low = ankles.iter().map(|a| a[side].y).fold(f32::MAX, f32::min);
        for f in 0..ankles.len() {
            let (a, b) = (
                ankles[f.saturating_sub(1)][side],
                ankles[(f + 1).min(ankles.len() - 1)][side],
            );
            let span = ((f + 1).min(ankles.len() - 1) - f.saturating_sub(1)).max(1) as f32 * dt;
            let speed = Vec3::new(b.x - a.x, 0.0, b.z - a.z).length() / span;
            out[f][side] =
                ankles[f][side].y < low + CONTACT_SHARE * leg && speed < STILL_SPEED * leg;
        }
    }
    out
}

/// What each foot stands on per frame (`None`: in the air), from its ankle's path and, when the
/// skeleton has toes, its toe joint's (`[left, right]` per frame, frames `dt` s apart; leg
/// length `leg` m): a foot is down while its ankle or its toe is low and nearly still
/// ([`contacts`], each against its own lowest height), without flicker ([`debounced`] with
/// [`MIN_SWING`] and [`MIN_STANCE`]); it pivots on the ankle while the ankle is down, else on
/// the toe (frames the debounce fills keep the pivot before them).
pub fn stances(
    ankles: &[[Vec3; 2]],
    toes: Option<&[[Vec3; 2]]>,
    dt: f32,
    leg: f32,
) -> Vec<[Option<Pivot>; 2]> {
    let heel = contacts(ankles, dt, leg);
    let ball = toes.map(|t| contacts(t, dt, leg));
    let ball_down = |f: usize, side: usize| ball.as_ref().is_some_and(|b| b[f][side]);
    let either: Vec<[bool; 2]> = (0..heel.len())
        .map(|f| [0, 1].map(|s| heel[f][s] || ball_down(f, s)))
        .collect();
    let down = debounced(&either, dt, MIN_SWING, MIN_STANCE);
    let mut out = vec![[None; 2]; down.len()];
    for side in 0..2 {
        let mut pivot = Pivot::Ankle;
        for f in 0..down.len() {
            if !down[f][side] {
                pivot = Pivot::Ankle;
                continue;
            }
            if heel[f][side] {
                pivot = Pivot::Ankle;
            } else if ball_down(f, side) {
                pivot = Pivot::Toe;
            }
            out[f][side] = Some(pivot);
        }
    }
    out
}

/// `planted` (per frame, `[left, right]`, frames `dt` s apart) without flicker: a swing
/// shorter than `min_swing` s is a foot that stayed down, then a contact shorter than
/// `min_stance` s is a foot that never landed. A 120 Hz capture's ankle speed crosses
/// [`STILL_SPEED`] back and forth around a heel strike, which [`contacts`] reports as landings a
/// few frames apart; the first and last frames keep what [`contacts`] said of them.
pub fn debounced(
    planted: &[[bool; 2]],
    dt: f32,
    min_swing: f32,
    min_stance: f32,
) -> Vec<[bool; 2]> {
    let mut out = planted.to_vec();
    for side in 0..2 {
        let mut runs = |value: bool, shortest: f32| {
            let n = out.len();
            let mut f = 0;
            while f < n {
                let start = f;
                while f < n && out[f][side] == out[start][side] {
                    f += 1;
                }
                let inner = start > 0 && f < n;
                if out[start][side] == value && inner && ((f - start) as f32 * dt) < shortest {
                    for g in &mut out[start..f] {
                        g[side] = !value;
                    }
                }
            }
        };
        runs(false, min_swing);
        runs(true, min_stance);
    }
    out
}

/// Turns the thigh and shin of `chain` (thigh, shin, foot) so the foot joint reaches `goal`
/// (as near as the leg's length allows), keeping the foot's world orientation.
pub fn two_bone(skel: &Skeleton, root: Vec3, local: &mut [Quat], chain: [usize; 3], goal: Vec3) {
    let mut g = vec![Quat::IDENTITY; skel.len()];
    kinematics::global_rotations_into(skel, local, &mut g);
    let c = kinematics::joint_position(skel, root, &g, chain[2]);
    two_bone_with(skel, root, local, &mut g, chain, c, goal);
}

/// [`two_bone`] with the pose's global orientations `g` already computed (they are updated for
/// the thigh and shin; joints below them are left stale) and the foot joint's position `c`
/// from them ([`kinematics::joint_position`]).
fn two_bone_with(
    skel: &Skeleton,
    root: Vec3,
    local: &mut [Quat],
    g: &mut [Quat],
    chain: [usize; 3],
    c: Vec3,
    goal: Vec3,
) {
    let [hip, knee, ankle] = chain;
    let pos = |g: &[Quat], j| kinematics::joint_position(skel, root, g, j);
    let (a, b) = (pos(g, hip), pos(g, knee));
    let (upper, lower) = ((b - a).length(), (c - b).length());
    if upper < 1e-5 || lower < 1e-5 {
        return;
    }
    let foot_world = g[ankle];
    let reach = (goal - a)
        .length()
        .clamp((upper - lower).abs() + 1e-4, upper + lower - 1e-4);
    // Knee: the interior angle that makes the hip-to-ankle distance `reach`.
    let cos_knee =
        |d: f32| ((upper * upper + lower * lower - d * d) / (2.0 * upper * lower)).clamp(-1.0, 1.0);
    let (now, want) = (cos_knee((c - a).length()).acos(), cos_knee(reach).acos());
    let axis = (c - a)
        .cross(b - a)
        .try_normalize()
        .unwrap_or_else(|| g[hip] * Vec3::X);
    // Opening the knee about `axis` by +δ or −δ: take the one that lands at the wanted reach.
    // The turn by −δ is the conjugate of the turn by +δ: the same bits, as the C library's
    // `sinf` is odd and its `cosf` even (glibc's and musl's are; Rust does not promise it).
    let open = Quat::from_axis_angle(axis, want - now);
    let landed = |r: Quat| b + r * (c - b);
    let (plus, minus) = (landed(open), landed(open.conjugate()));
    let (r, c1) = if ((plus - a).length() - reach).abs() <= ((minus - a).length() - reach).abs() {
        (open, plus)
    } else {
        (open.conjugate(), minus)
    };
    g[knee] = r * g[knee];
    // Hip: swing the whole leg so the ankle points at the goal.
    let swing = match ((c1 - a).try_normalize(), (goal - a).try_normalize()) {
        (Some(from), Some(to)) => Quat::from_rotation_arc(from, to),
        _ => Quat::IDENTITY,
    };
    let knee_rel = g[hip].conjugate() * g[knee];
    g[hip] = (swing * g[hip]).normalize();
    g[knee] = (g[hip] * knee_rel).normalize();
    let parent = |j: usize| skel.parents[j].map_or(Quat::IDENTITY, |p| g[p]);
    local[hip] = (parent(hip).conjugate() * g[hip]).normalize();
    local[knee] = (g[hip].conjugate() * g[knee]).normalize();
    local[ankle] = (g[knee].conjugate() * foot_world).normalize();
}

/// Holds each foot of `frames` (root translation, local rotations of `skel`) where it stood on
/// the first frame of each contact in `planted`, releasing over [`RELEASE_FRAMES`] frames.
pub fn lock(
    skel: &Skeleton,
    legs: [[usize; 3]; 2],
    frames: &mut [(Vec3, Vec<Quat>)],
    planted: &[[bool; 2]],
) {
    let mut g = vec![Quat::IDENTITY; skel.len()];
    for (side, chain) in legs.iter().enumerate() {
        let ankle = chain[2];
        let mut hold: Option<Vec3> = None;
        // Frames since the hold ended, and where the foot was held.
        let mut release: Option<(usize, Vec3)> = None;
        for (f, (root, local)) in frames.iter_mut().enumerate() {
            kinematics::global_rotations_into(skel, local, &mut g);
            let free = kinematics::joint_position(skel, *root, &g, ankle);
            let goal = if planted.get(f).is_some_and(|p| p[side]) {
                release = None;
                Some(*hold.get_or_insert(free))
            } else {
                if let Some(h) = hold.take() {
                    release = Some((0, h - free));
                }
                match &mut release {
                    Some((k, offset)) if *k < RELEASE_FRAMES => {
                        *k += 1;
                        let w = 1.0 - *k as f32 / (RELEASE_FRAMES + 1) as f32;
                        Some(free + *offset * w)
                    }
                    _ => None,
                }
            };
            if let Some(goal) = goal
                && (goal - free).length() > 1e-4
            {
                two_bone_with(skel, *root, local, &mut g, *chain, free, goal);
            }
        }
    }
}

/// Ankle positions (`[left, right]`) of `legs` on frames `frames` of `clip`; `posed` lists the
/// ankles with their ancestors ([`kinematics::with_ancestors`]).
pub fn ankle_path(
    clip: &Clip,
    legs: [[usize; 3]; 2],
    posed: &[usize],
    frames: std::ops::Range<usize>,
) -> Vec<[Vec3; 2]> {
    joint_paths(clip, [legs[0][2], legs[1][2]], posed, frames)
}

/// Positions of `joints` on frames `frames` of `clip`; `posed` lists them with their ancestors
/// ([`kinematics::with_ancestors`]).
pub fn joint_paths<const K: usize>(
    clip: &Clip,
    joints: [usize; K],
    posed: &[usize],
    frames: std::ops::Range<usize>,
) -> Vec<[Vec3; K]> {
    let mut g = vec![Quat::IDENTITY; clip.joints()];
    frames
        .map(|f| {
            kinematics::listed_rotations_into(
                &clip.skeleton,
                clip.frame_rotations(f),
                posed,
                &mut g,
            );
            joints.map(|j| {
                kinematics::joint_position(&clip.skeleton, clip.root_translation[f], &g, j)
            })
        })
        .collect()
}

/// Holds each foot of `clip` where it stood on the first frame of each contact in `stance`
/// (frame `f` of the clip is `stance[f]`, [`stances`]), like [`lock`], for motion whose feet
/// slide where they should stand (a reaction layered onto another motion, a body steered over
/// its feet):
/// - in a contact the point the foot pivots on keeps its horizontal place: the ankle, or, with
///   `toes` (the toe joint of each leg) and the heel lifted, the toe, the ankle following the
///   foot's own orientation about it; when the pivot passes from the ankle to the toe, the toe
///   is held where the held ankle puts it, so the hold carries on without a jump. The ankle
///   keeps the clip's own height (a reaction may lift it);
/// - a hold is let go over the whole swing that follows it (to the next contact, or `tail`
///   frames when none follows), easing out with a smoothstep, so the foot lands where the clip
///   puts it without a jerk;
/// - the correction of each leg joint turns by at most `max_turn` (rad) a frame, so a foot the
///   leg cannot hold smoothly (a knee near straight, a hold the clip pulls away from quickly)
///   slides rather than the leg snapping.
///
/// - with `floor` (per frame, `[left, right]`: the lowest height, m, of the foot's ankle and
///   toe in the motion the feet are planted by), no foot goes lower than it: a reaction that
///   lowers the body bends the knees rather than sinking the stance foot into the ground or
///   dragging the swing foot along it;
///
/// `posed` lists the ankles with their ancestors ([`kinematics::with_ancestors`]).
#[allow(clippy::too_many_arguments)]
pub fn plant(
    clip: &mut Clip,
    legs: [[usize; 3]; 2],
    toes: Option<[usize; 2]>,
    posed: &[usize],
    stance: &[[Option<Pivot>; 2]],
    floor: Option<&[[f32; 2]]>,
    tail: usize,
    max_turn: f32,
) {
    let (n, j) = (clip.frames(), clip.joints());
    let skel = clip.skeleton.clone();
    let mut g = vec![Quat::IDENTITY; j];
    let on = |f: usize, side: usize| stance.get(f).and_then(|p| p[side]);
    let down = |f: usize, side: usize| on(f, side).is_some();
    // Per leg: the held pivot and its horizontal place; the offset from the free foot when the
    // hold ended and the frames of its release; each chain joint's correction on the frame
    // before.
    let mut hold: [Option<(Pivot, Vec3)>; 2] = [None; 2];
    let mut release: [Option<(Vec3, usize, usize)>; 2] = [None; 2];
    let mut last = [[Quat::IDENTITY; 3]; 2];
    let cos_half = (0.5 * max_turn).cos();
    // The legs' global rotations are each their own (one pass serves both) unless they share
    // a joint.
    let shared = legs[0].iter().any(|i| legs[1].contains(i));
    for f in 0..n {
        let root = clip.root_translation[f];
        let local = &mut clip.rotations[f * j..(f + 1) * j];
        let mut posed_now = false;
        for (side, chain) in legs.iter().enumerate() {
            // No correction left (under ~1e-3 rad), nothing held or let go, no floor: a free
            // swing.
            let idle = last[side].iter().all(|q| q.w.abs() >= 1.0 - 1e-7);
            let lowest = floor.and_then(|fl| fl.get(f)).map(|fl| fl[side]);
            if idle
                && hold[side].is_none()
                && release[side].is_none()
                && !down(f, side)
                && lowest.is_none()
            {
                continue;
            }
            if !posed_now {
                kinematics::listed_rotations_into(&skel, local, posed, &mut g);
                posed_now = !shared;
            }
            let toe = toes.map(|t| t[side]);
            let free = kinematics::joint_position(&skel, root, &g, chain[2]);
            // The toe's offset from the ankle: the foot keeps its world orientation under the
            // correction, so this is the corrected foot's too.
            let to_toe = toe.map_or(Vec3::ZERO, |t| {
                kinematics::joint_position(&skel, root, &g, t) - free
            });
            let reach = to_toe.with_y(0.0);
            // How far the foot is below its floor.
            let lift = lowest.map_or(0.0, |fl| (fl - (free.y + to_toe.y.min(0.0))).max(0.0));
            // Where the ankle goes for a pivot held at `h`.
            let ankle_at = |(pivot, h): (Pivot, Vec3)| match pivot {
                Pivot::Ankle => h,
                Pivot::Toe => h - reach,
            };
            let goal = if let Some(pivot) = on(f, side) {
                release[side] = None;
                let pivot = if toe.is_some() { pivot } else { Pivot::Ankle };
                // The pivot held with the ankle at `ankle`.
                let placed = |ankle: Vec3| match pivot {
                    Pivot::Ankle => (pivot, ankle),
                    Pivot::Toe => (pivot, ankle + reach),
                };
                let held = match hold[side] {
                    Some((p, h)) if p == pivot => (p, h),
                    // The pivot changes: the new one where the held one puts it.
                    Some(old) => placed(ankle_at(old)),
                    None => placed(free),
                };
                hold[side] = Some(held);
                let a = ankle_at(held);
                Some(Vec3::new(a.x, free.y, a.z))
            } else {
                if let Some(held) = hold[side].take() {
                    let next = (f..n).find(|&k| down(k, side)).map_or(tail, |k| k - f + 1);
                    release[side] = Some(((ankle_at(held) - free).with_y(0.0), 0, next.max(1)));
                }
                match &mut release[side] {
                    Some((offset, k, len)) if *k < *len => {
                        *k += 1;
                        let x = *k as f32 / *len as f32;
                        Some(free + *offset * (1.0 - x * x * (3.0 - 2.0 * x)))
                    }
                    r => {
                        *r = None;
                        None
                    }
                }
            };
            let goal = match goal {
                Some(at) => Some(at + Vec3::Y * lift),
                None if lift > 0.0 => Some(free + Vec3::Y * lift),
                None => None,
            };
            let before = chain.map(|i| local[i]);
            if let Some(goal) = goal
                && (goal - free).length() > 1e-4
            {
                two_bone_with(&skel, root, local, &mut g, *chain, free, goal);
            }
            let last = &mut last[side];
            for (k, &i) in chain.iter().enumerate() {
                let want = local[i] * before[k].conjugate();
                // Within the frame's turn (|q·q'| = cos of half the angle between), as it is.
                if last[k].dot(want).abs() >= cos_half {
                    last[k] = want;
                    continue;
                }
                let turn = last[k].angle_between(want);
                let c = last[k].slerp(want, max_turn / turn);
                local[i] = (c * before[k]).normalize();
                last[k] = c;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mocap::Channel;

    fn leg() -> Skeleton {
        Skeleton {
            names: ["hip", "knee", "ankle"].map(String::from).to_vec(),
            parents: vec![None, Some(0), Some(1)],
            offsets: vec![
                Vec3::ZERO,
                Vec3::new(0.0, -0.45, 0.0),
                Vec3::new(0.0, -0.42, 0.0),
            ],
            end_sites: vec![],
            channels: vec![vec![Channel::Xrotation]; 3],
            reference: None,
        }
    }

    #[test]
    fn flicker_is_debounced_and_real_phases_are_kept() {
        // 120 Hz: the left foot's heel strike flickers (down 2 frames, up 3, down for good);
        // the right foot has a real 0.4 s swing and a one-frame blip inside its stance.
        let on = |spans: &[(usize, usize)], n: usize| -> Vec<bool> {
            (0..n)
                .map(|f| spans.iter().any(|&(a, b)| (a..b).contains(&f)))
                .collect()
        };
        let n = 120;
        let left = on(&[(0, 20), (40, 42), (45, 120)], n);
        let right = on(&[(0, 30), (78, 79), (80, 90), (91, 120)], n);
        let planted: Vec<[bool; 2]> = (0..n).map(|f| [left[f], right[f]]).collect();
        let out = debounced(&planted, 1.0 / 120.0, 0.1, 0.05);
        let side = |s: usize| out.iter().map(|p| p[s]).collect::<Vec<_>>();
        // Left: the 3-frame swing inside the landing is filled, then the 2+3+75 contact is one.
        assert_eq!(side(0), on(&[(0, 20), (40, 120)], n));
        // Right: its 48-frame swing stays; the 1-frame gap at 90 is filled; the lone frame at
        // 78 joins the stance after a 1-frame gap, so the landing is at 78.
        assert_eq!(side(1), on(&[(0, 30), (78, 120)], n));
        // Nothing to do on clean contacts; the first and last runs are left alone.
        let clean: Vec<[bool; 2]> = (0..n).map(|f| [f < 60, f >= 3]).collect();
        assert_eq!(debounced(&clean, 1.0 / 120.0, 0.1, 0.05), clean);
    }

    #[test]
    fn the_ankle_reaches_the_goal_and_the_foot_keeps_its_orientation() {
        let s = leg();
        let root = Vec3::new(0.0, 0.9, 0.0);
        let mut local = vec![
            Quat::from_rotation_x(-0.3),
            Quat::from_rotation_x(0.5),
            Quat::from_rotation_x(-0.2),
        ];
        let (_, before) = kinematics::global_pose(&s, root, &local);
        for goal in [
            Vec3::new(0.05, 0.1, 0.12),
            Vec3::new(-0.1, 0.1, -0.2),
            Vec3::new(0.0, 0.2, 0.3),
        ] {
            two_bone(&s, root, &mut local, [0, 1, 2], goal);
            let (p, g) = kinematics::global_pose(&s, root, &local);
            assert!((p[2] - goal).length() < 1e-3, "{} vs {goal}", p[2]);
            assert!(g[2].dot(before[2]).abs() > 0.9999, "foot turned");
            // Bone lengths are offsets: unchanged by construction; the knee stays bent one way.
            assert!(((p[1] - p[0]).length() - 0.45).abs() < 1e-4);
        }
    }

    #[test]
    fn a_planted_foot_stays_and_is_released_smoothly() {
        let s = leg();
        // The hip glides forward over a foot the source says is planted for 10 frames.
        let bent = vec![
            Quat::from_rotation_x(-0.3),
            Quat::from_rotation_x(0.6),
            Quat::IDENTITY,
        ];
        let mut frames: Vec<(Vec3, Vec<Quat>)> = (0..16)
            .map(|f| (Vec3::new(0.0, 0.88, 0.01 * f as f32), bent.clone()))
            .collect();
        let planted: Vec<[bool; 2]> = (0..16).map(|f| [f < 10, false]).collect();
        lock(&s, [[0, 1, 2], [0, 1, 2]], &mut frames, &planted);
        let ankle = |(r, l): &(Vec3, Vec<Quat>)| kinematics::global_pose(&s, *r, l).0[2];
        let first = ankle(&frames[0]);
        for fr in &frames[..10] {
            assert!((ankle(fr) - first).length() < 1e-3);
        }
        let steps: Vec<f32> = frames
            .windows(2)
            .map(|w| (ankle(&w[1]) - ankle(&w[0])).length())
            .collect();
        assert!(steps.iter().all(|&d| d < 0.04), "{steps:?}");
        assert!(
            (ankle(&frames[15]).z - first.z - 0.15).abs() < 1e-3,
            "released"
        );
    }

    #[test]
    fn planted_feet_stay_where_a_steered_body_would_slide_them() {
        let dir = crate::mocap::data_dir().expect("shared mocap (set RECOIL_MOCAP_DIR)");
        let mut clip =
            crate::mocap::bvh::read_file(dir.join("lafan1/segments/walk1_subject1_walk2.bvh"))
                .unwrap();
        clip.apply(&crate::mocap::LoadOptions::default());
        let clip = clip.slice(30, 90); // 2 s at 30 Hz
        let skel = clip.skeleton.clone();
        let map = super::super::roles::solve(&skel);
        let legs = legs(&map).expect("two legs");
        let leg = map.leg_length(&skel).unwrap();
        let posed = kinematics::with_ancestors(&skel, [legs[0][2], legs[1][2]]);
        let dt = clip.frame_time;
        let planted = debounced(
            &contacts(&ankle_path(&clip, legs, &posed, 0..clip.frames()), dt, leg),
            dt,
            0.1,
            0.1,
        );
        // The body steered sideways, up to 15 cm after a second: every planted foot slides.
        let mut steered = clip.clone();
        for (f, r) in steered.root_translation.iter_mut().enumerate() {
            r.x += 0.15 * (f as f32 * dt).min(1.0);
        }
        let slide = |c: &Clip| {
            let a = ankle_path(c, legs, &posed, 0..c.frames());
            let mut s = 0.0;
            for f in 1..a.len() {
                for side in 0..2 {
                    if planted[f][side] && planted[f - 1][side] {
                        s += (a[f][side] - a[f - 1][side]).with_y(0.0).length();
                    }
                }
            }
            s
        };
        let (captured, before) = (slide(&clip), slide(&steered));
        let max_turn = 4.0 * dt;
        let mut held = steered.clone();
        let stance: Vec<_> = planted
            .iter()
            .map(|p| p.map(|down| down.then_some(Pivot::Ankle)))
            .collect();
        plant(&mut held, legs, None, &posed, &stance, None, 6, max_turn);
        let after = slide(&held);
        assert!(
            before > captured + 0.05 && after <= captured,
            "planted feet slid {before:.3} m steered, {after:.3} m planted ({captured:.3} m captured)"
        );
        // The root and everything but the legs are the steered clip's; no leg joint's
        // correction turns faster than allowed.
        assert_eq!(held.root_translation, steered.root_translation);
        let j = skel.len();
        let leg_joints: Vec<usize> = legs.iter().flatten().copied().collect();
        for f in 0..held.frames() {
            for i in 0..j {
                let (a, b) = (held.rotations[f * j + i], steered.rotations[f * j + i]);
                if !leg_joints.contains(&i) {
                    assert_eq!(a, b, "joint {i} frame {f}");
                } else if f > 0 {
                    let c = a * b.conjugate();
                    let c0 = held.rotations[(f - 1) * j + i]
                        * steered.rotations[(f - 1) * j + i].conjugate();
                    assert!(
                        c.angle_between(c0) <= max_turn + 1e-4,
                        "joint {i} frame {f}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_lowered_body_bends_the_knee_instead_of_lowering_the_foot() {
        let s = leg();
        let bent = vec![
            Quat::from_rotation_x(-0.3),
            Quat::from_rotation_x(0.6),
            Quat::IDENTITY,
        ];
        // The hip sinks 6 cm over 20 frames while the foot swings forward, off the ground.
        let mut clip = Clip {
            skeleton: std::sync::Arc::new(s.clone()),
            frame_time: 1.0 / 30.0,
            root_translation: (0..20)
                .map(|f| Vec3::new(0.0, 0.88 - 0.003 * f as f32, 0.02 * f as f32))
                .collect(),
            rotations: (0..20).flat_map(|_| bent.clone()).collect(),
            translations: None,
        };
        let posed = [0, 1, 2];
        let ankle = |c: &Clip, f: usize| {
            kinematics::global_pose(&s, c.root_translation[f], c.frame_rotations(f)).0[2]
        };
        // The motion it was planted by kept the foot at the first frame's height.
        let floor: Vec<[f32; 2]> = vec![[ankle(&clip, 0).y; 2]; 20];
        let stance = vec![[None; 2]; 20];
        let free = clip.clone();
        plant(
            &mut clip,
            [[0, 1, 2]; 2],
            None,
            &posed,
            &stance,
            Some(&floor),
            6,
            0.2,
        );
        for f in 0..20 {
            let (a, b) = (ankle(&clip, f), ankle(&free, f));
            assert!(
                (a.y - floor[f][0]).abs() < 2e-3,
                "frame {f}: ankle at {} m",
                a.y
            );
            assert!(
                (a - b).with_y(0.0).length() < 2e-3,
                "frame {f}: moved sideways"
            );
        }
        assert!(
            ankle(&free, 19).y < floor[19][0] - 0.05,
            "the free foot sank"
        );
        // The knee took it: more bent than in the free pose.
        let knee = |c: &Clip| c.frame_rotations(19)[1].angle_between(Quat::IDENTITY);
        assert!(knee(&clip) > knee(&free) + 0.05);
    }

    #[test]
    fn a_running_foot_is_held_at_its_toe() {
        // A run's heel barely touches down: each stance is on the ball of the foot, which
        // planting must hold where the ankle alone would let it roll away.
        let dir = crate::mocap::data_dir().expect("shared mocap (set RECOIL_MOCAP_DIR)");
        let mut clip =
            crate::mocap::bvh::read_file(dir.join("lafan1/segments/run2_subject4_run2.bvh"))
                .unwrap();
        clip.apply(&crate::mocap::LoadOptions::default());
        let clip = clip.slice(0, 60.min(clip.frames()));
        let skel = clip.skeleton.clone();
        let map = super::super::roles::solve(&skel);
        let legs = legs(&map).expect("two legs");
        let toes = toes(&skel, &map, legs).expect("toes below both feet");
        let leg = map.leg_length(&skel).unwrap();
        let joints = [legs[0][2], legs[1][2], toes[0], toes[1]];
        let posed = kinematics::with_ancestors(&skel, joints);
        let dt = clip.frame_time;
        let paths = |c: &Clip| joint_paths(c, joints, &posed, 0..c.frames());
        let split = |p: &[[Vec3; 4]]| -> (Vec<[Vec3; 2]>, Vec<[Vec3; 2]>) {
            p.iter().map(|q| ([q[0], q[1]], [q[2], q[3]])).unzip()
        };
        let (ankles, toe_path) = split(&paths(&clip));
        let stance = stances(&ankles, Some(&toe_path), dt, leg);
        let on_toe = stance
            .iter()
            .flatten()
            .filter(|s| **s == Some(Pivot::Toe))
            .count();
        assert!(on_toe >= 4, "{on_toe} frames on a toe in a 2 s run");
        // The horizontal travel of what each foot stands on, frame to frame within a stance.
        let slide = |c: &Clip| {
            let (a, t) = split(&paths(c));
            let mut s = 0.0;
            for f in 1..a.len() {
                for side in 0..2 {
                    let at = |k: usize| match stance[f][side] {
                        Some(Pivot::Toe) => t[k][side],
                        _ => a[k][side],
                    };
                    if stance[f][side].is_some() && stance[f - 1][side] == stance[f][side] {
                        s += (at(f) - at(f - 1)).with_y(0.0).length();
                    }
                }
            }
            s
        };
        let mut steered = clip.clone();
        for (f, r) in steered.root_translation.iter_mut().enumerate() {
            r.x += 0.3 * (f as f32 * dt).min(1.0);
        }
        let (captured, before) = (slide(&clip), slide(&steered));
        let mut held = steered.clone();
        plant(
            &mut held,
            legs,
            Some(toes),
            &posed,
            &stance,
            None,
            6,
            4.0 * dt,
        );
        let after = slide(&held);
        // Held at the ankle only, the rolling foot's toe keeps sliding with the body.
        let mut ankle_only = steered.clone();
        let by_ankle: Vec<_> = stance
            .iter()
            .map(|s| s.map(|p| p.map(|_| Pivot::Ankle)))
            .collect();
        plant(
            &mut ankle_only,
            legs,
            None,
            &posed,
            &by_ankle,
            None,
            6,
            4.0 * dt,
        );
        assert!(
            before > captured + 0.05 && after <= captured && after < slide(&ankle_only),
            "pivots slid {before:.3} m steered, {after:.3} m planted at the toe, {:.3} m at the \
             ankle ({captured:.3} m captured)",
            slide(&ankle_only)
        );
    }
}
