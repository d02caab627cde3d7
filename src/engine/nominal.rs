//! The nominal future of streamed poses: what the character would do if nobody pushed it.
//!
//! Locomotion repeats: a walk or run cycle (two steps) lasts 0.5–1.6 s. When the history holds a
//! cycle and its last frames recur one period earlier ([`find_period`]), the future is the last
//! cycle again ([`periodic`]): local joint rotations and root height one period back, the root's
//! horizontal steps and facing those of one period back turned by what the character turned
//! over that period. The cycle never repeats exactly: the small mismatch at the seam (the
//! current pose against the pose one period back) is carried as an offset that fades out with a
//! critically damped decay of [`SEAM_TIME`], so the future starts on the current pose.
//! Without a period (standing up, a turn on the spot, too little history) the caller falls back
//! to [`super::predict::extrapolate`] (constant velocities).

use glam::{Quat, Vec3};

use crate::mocap::Clip;
use crate::mocap::kinematics::HeadingRule;

/// Shortest and longest cycle (s) looked for.
pub const PERIOD_RANGE: (f32, f32) = (0.5, 1.6);
/// Seconds of the newest history compared with one period earlier.
pub const WINDOW: f32 = 0.25;
/// A period counts when the compared frames' joints differ by at most this much on average
/// (1 − |q·q'| ≈ θ²/8: 0.001 is ≈ 5°). Looser lets in the turns and changes of gait of LAFAN1's
/// takes, where repeating the last cycle guesses no better than constant velocities.
pub const MAX_MISMATCH: f32 = 0.001;
/// Time constant (s) of the fading of the seam offset.
pub const SEAM_TIME: f32 = 0.1;
/// The coarse period search looks at about this many frames per second.
const COARSE_RATE: f32 = 30.0;

/// A term 1 − |q·q'| of unit quaternions is ≥ 0 but for rounding: never below this.
const TERM_FLOOR: f32 = -1e-6;

/// Mean joint mismatch (1 − |q·q'|, non-root joints) between the frames of `clip` in the
/// window ending at `p` and the frames `lag` earlier, sampled every `step` frames; or `None` as
/// soon as the frames compared so far show it cannot come out at or below `bound` (the best
/// lag's so far), whatever the remaining terms (each ≥ [`TERM_FLOOR`]; a margin of 0.1 % covers
/// the rounding of the sum). A value returned is the whole window's, summed in the same order.
fn mismatch_below(
    clip: &Clip,
    p: usize,
    lag: usize,
    window: usize,
    step: usize,
    bound: f32,
) -> Option<f32> {
    let j = clip.joints();
    let step = step.max(1);
    // At least one frame of at least one non-root joint: `search_period` needs two joints.
    debug_assert!(j >= 2, "a mismatch needs a joint below the root");
    let terms = (j - 1) * (window / step + 1);
    let (mut sum, mut n) = (0.0, 0usize);
    for k in (0..=window).step_by(step) {
        let (a, b) = (
            clip.frame_rotations(p - k),
            clip.frame_rotations(p - k - lag),
        );
        for i in 1..j {
            sum += 1.0 - a[i].dot(b[i]).abs();
        }
        n += j - 1;
        let least = sum + TERM_FLOOR * (terms - n) as f32;
        if least / terms as f32 > bound * (1.0 + 1e-3) {
            return None;
        }
    }
    Some(sum / n as f32)
}

/// The locomotion period at frame `p` of `clip` (frames), if the history before `p` repeats:
/// [`best_period`] accepted under [`MAX_MISMATCH`].
pub fn find_period(clip: &Clip, p: usize) -> Option<usize> {
    search_period(clip, p, MAX_MISMATCH).and_then(|(lag, err)| (err <= MAX_MISMATCH).then_some(lag))
}

/// The lag (frames) in [`PERIOD_RANGE`] with the least mean joint mismatch (1 − |q·q'|) between
/// the [`WINDOW`] before frame `p` and the frames one lag earlier, searched coarsely then refined
/// frame by frame, and that mismatch; `None` when the history is shorter than the range.
pub fn best_period(clip: &Clip, p: usize) -> Option<(usize, f32)> {
    search_period(clip, p, f32::INFINITY)
}

/// [`best_period`], where a lag whose mismatch is above `limit` need not be found: such lags
/// stop being compared early, and `None` (or a lag above `limit`) may come back when no lag is
/// at or below it. The coarse pass is held to `limit` only when it compares every frame (at
/// ~30 frames/s), where it measures what the refinement does.
fn search_period(clip: &Clip, p: usize, limit: f32) -> Option<(usize, f32)> {
    let dt = clip.frame_time;
    let window = (WINDOW / dt).round() as usize;
    let lo = (PERIOD_RANGE.0 / dt).round() as usize;
    let hi = ((PERIOD_RANGE.1 / dt).round() as usize).min(p.checked_sub(window + 1)?);
    if clip.joints() < 2 || lo > hi {
        return None;
    }
    let step = ((1.0 / (COARSE_RATE * dt)).round() as usize).max(1);
    // The shortest lag of least mismatch. The lags are compared best-looking first (by the
    // current frame alone), so the bound is tight early and most lags stop after a frame or two.
    let best = |lags: &mut dyn Iterator<Item = usize>, s: usize, limit: f32| {
        let j = clip.joints();
        let now = clip.frame_rotations(p);
        let mut order: Vec<(f32, usize)> = lags
            .map(|l| {
                let back = clip.frame_rotations(p - l);
                let e: f32 = (1..j).map(|i| 1.0 - now[i].dot(back[i]).abs()).sum();
                (e, l)
            })
            .collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut best: Option<(f32, usize)> = None;
        for (_, l) in order {
            let bound = best.map_or(limit, |b| b.0.min(limit));
            if let Some(e) = mismatch_below(clip, p, l, window, s, bound)
                && best.is_none_or(|(be, bl)| match e.total_cmp(&be) {
                    std::cmp::Ordering::Less => true,
                    std::cmp::Ordering::Equal => l < bl,
                    std::cmp::Ordering::Greater => false,
                })
            {
                best = Some((e, l));
            }
        }
        best
    };
    let coarse_limit = if step == 1 { limit } else { f32::INFINITY };
    let (_, coarse) = best(&mut (lo..=hi).step_by(step), step, coarse_limit)?;
    let around = coarse.saturating_sub(step).max(lo)..=(coarse + step).min(hi);
    let (err, lag) = best(&mut around.into_iter(), 1, limit)?;
    Some((lag, err))
}

/// The heading turn (rad about +Y, in (−π, π]) from frame `p − lag` to frame `p`: what the
/// character turned over one cycle.
pub fn cycle_turn(clip: &Clip, p: usize, lag: usize) -> f32 {
    cycle_turn_with(&HeadingRule::for_skeleton(&clip.skeleton), clip, p, lag)
}

/// [`cycle_turn`] with the skeleton's heading rule already solved.
pub fn cycle_turn_with(rule: &HeadingRule, clip: &Clip, p: usize, lag: usize) -> f32 {
    use std::f32::consts::{PI, TAU};
    let turn =
        super::heading_with(rule, clip, p).yaw - super::heading_with(rule, clip, p - lag).yaw;
    (turn + PI).rem_euclid(TAU) - PI
}

/// Critically damped fade from 1 at t = 0 to 0.
fn fade(t: f32) -> f32 {
    let x = t / SEAM_TIME;
    (1.0 + x) * (-x).exp()
}

/// `motion` (whose frame `p` is now) with the frames after `p` replaced by `frames` frames of
/// the last cycle repeated ([`find_period`]); `None` without a period. `yaw_turn` is the
/// heading turn (rad, about +Y) over one period.
pub fn periodic(motion: &Clip, p: usize, frames: usize, lag: usize, yaw_turn: f32) -> Clip {
    periodic_onto(motion.slice(0, p + 1), p, frames, lag, yaw_turn)
}

/// [`periodic`] in place on an owned `motion` (its buffers grow only if they have no room).
pub fn periodic_onto(motion: Clip, p: usize, frames: usize, lag: usize, yaw_turn: f32) -> Clip {
    let mut out = motion;
    let j = out.joints();
    out.root_translation.truncate(p + 1);
    out.rotations.truncate((p + 1) * j);
    if let Some(t) = out.translations.as_mut() {
        t.truncate((p + 1) * j);
    }
    let motion = &out;
    let dt = motion.frame_time;
    let turn = Quat::from_rotation_y(yaw_turn);
    // Seam offsets: the current pose against the one a period back (turned).
    let (now, back) = (motion.frame_rotations(p), motion.frame_rotations(p - lag));
    let seam: Vec<Vec3> = (0..j)
        .map(|i| {
            let b = if i == 0 { turn * back[0] } else { back[i] };
            let mut d = now[i] * b.conjugate();
            if d.w < 0.0 {
                d = -d;
            }
            d.to_scaled_axis()
        })
        .collect();
    let height = motion.root_translation[p].y - motion.root_translation[p - lag].y;
    // A joint's seam offset below the inertialization's negligible one (rad) is not applied.
    let seam_size: Vec<f32> = seam.iter().map(|s| s.length()).collect();
    out.root_translation.reserve(frames);
    out.rotations.reserve(frames * j);
    for k in 1..=frames {
        let (g, s) = (p + k, p + k - lag);
        let w = fade(k as f32 * dt);
        let step = turn * (out.root_translation[s] - out.root_translation[s - 1]).with_y(0.0);
        let mut r = out.root_translation[g - 1] + step;
        r.y = out.root_translation[s].y + height * w;
        out.root_translation.push(r);
        for i in 0..j {
            let src = out.rotations[s * j + i];
            let src = if i == 0 { turn * src } else { src };
            let q = if seam_size[i] * w < super::blend::NEGLIGIBLE_OFFSET {
                src
            } else {
                Quat::from_scaled_axis(seam[i] * w) * src
            };
            out.rotations.push(q.normalize());
        }
    }
    out
}

/// A point of the path a client's character was going to follow ([`follow_path`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathPoint {
    /// Seconds after the push.
    pub time: f32,
    /// The root's position then (m, world frame; only its horizontal part is used).
    pub position: Vec3,
}

/// At most this many points in an intended path.
pub const MAX_PATH_POINTS: usize = 64;
/// Latest time (s after the push) of an intended path's point.
pub const MAX_PATH_TIME: f32 = 10.0;
/// Fastest horizontal speed (m/s) between an intended path's points.
pub const MAX_PATH_SPEED: f32 = 15.0;

/// Checks an intended path: at most [`MAX_PATH_POINTS`] points, finite, times strictly
/// increasing in (0, [`MAX_PATH_TIME`]] s, and no faster than [`MAX_PATH_SPEED`] between points.
/// The error says which point is wrong and why.
pub fn check_path(path: &[PathPoint]) -> Result<(), String> {
    if path.len() > MAX_PATH_POINTS {
        return Err(format!(
            "intended_path has {} points, more than {MAX_PATH_POINTS}",
            path.len()
        ));
    }
    let mut prev: Option<&PathPoint> = None;
    for (i, p) in path.iter().enumerate() {
        if !(p.time.is_finite() && p.position.is_finite()) {
            return Err(format!("intended_path[{i}] is not finite"));
        }
        let after = prev.map_or(0.0, |q| q.time);
        if !(p.time > after && p.time <= MAX_PATH_TIME) {
            return Err(format!(
                "intended_path[{i}].time = {} s must be after {after} s and at most {MAX_PATH_TIME} s",
                p.time
            ));
        }
        if let Some(q) = prev {
            let speed = (p.position - q.position).with_y(0.0).length() / (p.time - q.time);
            if speed > MAX_PATH_SPEED {
                return Err(format!(
                    "intended_path[{i}] is {speed:.1} m/s from the point before, faster than {MAX_PATH_SPEED} m/s"
                ));
            }
        }
        prev = Some(p);
    }
    Ok(())
}

/// The intended path's horizontal position `t` s after now (the root at `now`): linear between
/// its points, from `now` (t = 0) to the first, and on at the last segment's velocity after
/// the last point.
pub fn path_at(now: Vec3, path: &[PathPoint], t: f32) -> Vec3 {
    let point = |i: usize| {
        if i == 0 {
            PathPoint {
                time: 0.0,
                position: now,
            }
        } else {
            path[i - 1]
        }
    };
    // The segment [i - 1, i] holding t (`now` counting as point 0), or the last one past the
    // end.
    let i = (1 + path.partition_point(|q| q.time < t)).min(path.len());
    let (a, b) = (point(i - 1), point(i));
    a.position
        .lerp(b.position, (t - a.time) / (b.time - a.time))
}

/// Puts the nominal future of `motion` (frame `p` is now) on an intended path: the root's
/// horizontal position at frame `p + k` becomes the path's at `k·dt` s ([`path_at`]). Heights
/// and joint rotations stay as guessed.
pub fn follow_path(motion: &mut Clip, p: usize, path: &[PathPoint]) {
    if path.is_empty() {
        return;
    }
    let dt = motion.frame_time;
    let now = motion.root_translation[p];
    for g in p + 1..motion.frames() {
        let q = path_at(now, path, (g - p) as f32 * dt);
        let r = &mut motion.root_translation[g];
        r.x = q.x;
        r.z = q.z;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mocap::Skeleton;
    use std::sync::Arc;

    /// A two-joint "walker": joint 1 swings with period `period` s, the root goes +Z at 1 m/s
    /// with a lateral sway of the same period.
    fn walker(period: f32, frames: usize, dt: f32) -> Clip {
        let mut clip = Clip {
            skeleton: Arc::new(Skeleton::hip_and_leg()),
            frame_time: dt,
            root_translation: Vec::new(),
            rotations: Vec::new(),
            translations: None,
        };
        for f in 0..frames {
            let ph = std::f32::consts::TAU * f as f32 * dt / period;
            clip.root_translation
                .push(Vec3::new(0.03 * ph.sin(), 0.9, f as f32 * dt));
            clip.rotations.push(Quat::IDENTITY);
            clip.rotations.push(Quat::from_rotation_x(0.4 * ph.sin()));
        }
        clip
    }

    /// The period search written out without pruning: every lag's whole mismatch, the first
    /// least one in lag order, coarse then refined.
    fn exhaustive_period(clip: &Clip, p: usize) -> Option<(usize, f32)> {
        let dt = clip.frame_time;
        let window = (WINDOW / dt).round() as usize;
        let lo = (PERIOD_RANGE.0 / dt).round() as usize;
        let hi = ((PERIOD_RANGE.1 / dt).round() as usize).min(p.checked_sub(window + 1)?);
        let step = ((1.0 / (COARSE_RATE * dt)).round() as usize).max(1);
        // With no bound, a lag is never cut short: its whole mismatch.
        let mismatch = |lag: usize, s: usize| {
            mismatch_below(clip, p, lag, window, s, f32::INFINITY).expect("no bound")
        };
        let best = |lags: Vec<usize>, s: usize| {
            lags.into_iter()
                .map(|l| (mismatch(l, s), l))
                .min_by(|a, b| a.0.total_cmp(&b.0))
        };
        let (_, coarse) = best((lo..=hi).step_by(step).collect(), step)?;
        let around = coarse.saturating_sub(step).max(lo)..=(coarse + step).min(hi);
        let (err, lag) = best(around.collect(), 1)?;
        Some((lag, err))
    }

    #[test]
    fn the_pruned_period_search_finds_what_comparing_every_lag_does() {
        // Walkers of several periods at 30 and 120 frames/s, with a few joints of pseudo-random
        // jitter (none, a little, enough that no period passes).
        let mut seed = 7u32;
        let mut noise = move || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) as f32 / (1u32 << 24) as f32 - 0.5
        };
        let (mut found, mut cases) = (0, 0);
        for fps in [30.0f32, 120.0] {
            for period in [0.6f32, 0.93, 1.27] {
                for jitter in [0.0f32, 0.01, 0.2] {
                    let dt = 1.0 / fps;
                    let mut clip = walker(period, (2.2 * fps) as usize, dt);
                    for q in clip.rotations.iter_mut().skip(1).step_by(2) {
                        *q = (Quat::from_rotation_z(jitter * noise()) * *q).normalize();
                    }
                    for p in [(1.9 * fps) as usize, clip.frames() - 1] {
                        let want = exhaustive_period(&clip, p);
                        assert_eq!(
                            best_period(&clip, p),
                            want,
                            "{fps} fps, {period} s, {jitter}"
                        );
                        let accepted = want.and_then(|(l, e)| (e <= MAX_MISMATCH).then_some(l));
                        assert_eq!(find_period(&clip, p), accepted, "{fps} fps, {period} s");
                        found += accepted.is_some() as usize;
                        cases += 1;
                    }
                }
            }
        }
        // Both outcomes were exercised.
        assert!(
            found > 0 && found < cases,
            "{found} of {cases} found a period"
        );
    }

    fn point(time: f32, x: f32, z: f32) -> PathPoint {
        PathPoint {
            time,
            position: Vec3::new(x, 5.0, z),
        }
    }

    #[test]
    fn the_future_root_follows_an_intended_path() {
        let dt = 0.1;
        let mut clip = walker(1.1, 30, dt);
        let p = 19;
        let before = clip.clone();
        let now = clip.root_translation[p];
        // Straight on for 0.2 s, then left; then on at the last segment's velocity.
        let path = [
            point(0.2, now.x, now.z + 0.2),
            point(0.4, now.x + 0.4, now.z + 0.2),
        ];
        follow_path(&mut clip, p, &path);
        let at = |k: usize| clip.root_translation[p + k] - now;
        for (k, want) in [
            (1, (0.0, 0.1)),
            (2, (0.0, 0.2)),
            (3, (0.2, 0.2)),
            (4, (0.4, 0.2)),
            (6, (0.8, 0.2)),
        ] {
            let d = at(k);
            assert!(
                (d.x - want.0).abs() < 1e-5 && (d.z - want.1).abs() < 1e-5,
                "frame +{k}: {d}"
            );
            // Height and joints stay the guessed future's.
            assert_eq!(
                clip.root_translation[p + k].y,
                before.root_translation[p + k].y
            );
        }
        assert_eq!(clip.rotations, before.rotations);
        assert_eq!(&clip.root_translation[..=p], &before.root_translation[..=p]);
    }

    #[test]
    fn bad_intended_paths_are_refused_with_the_reason() {
        assert!(check_path(&[]).is_ok());
        assert!(check_path(&[point(0.1, 0.0, 0.1), point(0.5, 0.0, 2.0)]).is_ok());
        for (path, reason) in [
            (vec![point(0.0, 0.0, 0.0)], "intended_path[0].time = 0 s"),
            (
                vec![point(0.3, 0.0, 0.0), point(0.2, 0.0, 0.0)],
                "intended_path[1].time = 0.2 s must be after 0.3 s",
            ),
            (vec![point(11.0, 0.0, 0.0)], "at most 10 s"),
            (
                vec![point(f32::NAN, 0.0, 0.0)],
                "intended_path[0] is not finite",
            ),
            (
                vec![point(0.1, 0.0, 0.0), point(0.2, 0.0, 3.0)],
                "intended_path[1] is 30.0 m/s",
            ),
            (vec![point(0.1, 0.0, 0.0); 65], "has 65 points"),
        ] {
            let e = check_path(&path).unwrap_err();
            assert!(e.contains(reason), "{e:?} should say {reason:?}");
        }
    }

    #[test]
    fn a_cycle_is_found_and_repeated() {
        let dt = 1.0 / 30.0;
        let clip = walker(1.1, 120, dt);
        let p = 70;
        let lag = find_period(&clip, p).expect("a period");
        assert!((lag as f32 * dt - 1.1).abs() < 0.05, "lag {lag}");
        let out = periodic(&clip, p, 40, lag, 0.0);
        assert_eq!(out.frames(), p + 41);
        for f in p..p + 41 {
            let e = (out.root_translation[f] - clip.root_translation[f]).length();
            assert!(e < 0.02, "frame {f}: root off by {e} m");
            let a = out.frame_rotations(f)[1].angle_between(clip.frame_rotations(f)[1]);
            assert!(a < 0.05, "frame {f}: leg off by {a} rad");
        }
    }

    #[test]
    fn no_period_without_a_cycle_in_the_history() {
        let dt = 1.0 / 30.0;
        let mut clip = walker(1.1, 80, dt);
        // The leg only ever swings further: nothing repeats.
        for f in 0..80 {
            clip.rotations[f * 2 + 1] = Quat::from_rotation_x(0.02 * f as f32);
        }
        assert_eq!(find_period(&clip, 79), None);
        assert_eq!(find_period(&walker(1.1, 21, dt), 20), None, "too short");
    }
}
