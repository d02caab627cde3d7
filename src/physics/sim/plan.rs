//! Which pushes to simulate: push times along every base clip × exertion × strength ×
//! direction, with seeded jitter (impulse within its band, direction within its bin, time).

use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{PushSpec, SimConfig};
use crate::labels::{Direction, Exertion, MotionType, Strength};

/// A base clip as the planner sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct BaseClip {
    pub motion: MotionType,
    pub frames: usize,
    pub frame_time: f32,
}

/// How many pushes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Preset {
    /// Every motion type × exertion × strength × direction twice, each time from a different
    /// base clip, at one seeded push time.
    Sample,
    /// Every push time of every base clip × every exertion × strength × direction.
    Full,
}

/// Seconds between push times in the full preset.
pub const PUSH_SPACING: f32 = 2.0;
/// Least history (s) before a push (the detector ignores the first 0.25 s of a clip).
pub const MIN_HISTORY: f32 = 0.5;
/// Seconds a push lasts (the manifest example's figure; a shove of a tenth of a second).
pub const PUSH_DURATION: f32 = 0.1;
/// Direction jitter (rad) either side of a bin's centre (bins are ±45°).
const DIRECTION_JITTER: f32 = 0.35;

/// One push to simulate.
#[derive(Clone, Debug, PartialEq)]
pub struct Job {
    /// Index into the base clips.
    pub clip: usize,
    pub push: PushSpec,
    pub strength: Strength,
    pub direction: Direction,
    /// The job's own seed (from the run's seed and the job's place in the plan).
    pub seed: u64,
}

/// Frames where a push may start: `MIN_HISTORY` in, `cfg.after` (+1 frame) before the end.
pub fn push_range(clip: &BaseClip, cfg: &SimConfig) -> Option<(usize, usize)> {
    let lo = (MIN_HISTORY / clip.frame_time).ceil() as usize;
    let after = (cfg.after / clip.frame_time).ceil() as usize + 1;
    let hi = clip.frames.checked_sub(after)?;
    (lo < hi).then_some((lo, hi))
}

/// Push times (frames) of the full preset: every `PUSH_SPACING` seconds through the range.
pub fn push_times(clip: &BaseClip, cfg: &SimConfig) -> Vec<usize> {
    let Some((lo, hi)) = push_range(clip, cfg) else {
        return Vec::new();
    };
    let step = ((PUSH_SPACING / clip.frame_time).round() as usize).max(1);
    (lo..hi).step_by(step).collect()
}

/// Every (exertion, strength, direction) combination, in a fixed order.
pub fn combinations() -> Vec<(Exertion, Strength, Direction)> {
    let mut out = Vec::new();
    for &e in Exertion::ALL {
        for &s in Strength::ALL {
            for &d in Direction::ALL {
                out.push((e, s, d));
            }
        }
    }
    out
}

/// The plan for a set of base clips. Deterministic for a seed.
pub fn plan(clips: &[BaseClip], preset: Preset, seed: u64, cfg: &SimConfig) -> Vec<Job> {
    let combos = combinations();
    let mut jobs = Vec::new();
    match preset {
        Preset::Full => {
            for (ci, clip) in clips.iter().enumerate() {
                for frame in push_times(clip, cfg) {
                    for &(e, s, d) in &combos {
                        jobs.push((ci, Some(frame), e, s, d));
                    }
                }
            }
        }
        Preset::Sample => {
            for &m in MotionType::ALL {
                let usable: Vec<usize> = (0..clips.len())
                    .filter(|&i| clips[i].motion == m && push_range(&clips[i], cfg).is_some())
                    .collect();
                if usable.is_empty() {
                    continue;
                }
                for (k, &(e, s, d)) in combos.iter().enumerate() {
                    for r in 0..2 {
                        let ci = usable[(k * 2 + r) % usable.len()];
                        jobs.push((ci, None, e, s, d));
                    }
                }
            }
        }
    }
    jobs.into_iter()
        .enumerate()
        .map(|(i, (ci, frame, e, s, d))| make_job(&clips[ci], ci, frame, (e, s, d), seed, i, cfg))
        .collect()
}

fn make_job(
    clip: &BaseClip,
    ci: usize,
    frame: Option<usize>,
    (exertion, strength, direction): (Exertion, Strength, Direction),
    seed: u64,
    index: usize,
    cfg: &SimConfig,
) -> Job {
    let job_seed = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(index as u64);
    let mut rng = ChaCha8Rng::seed_from_u64(job_seed);
    let (lo, hi) = push_range(clip, cfg).expect("planned clips have a push range");
    let frame = match frame {
        // Full preset: the grid time, jittered by up to a quarter of the spacing.
        Some(f) => {
            let j = (PUSH_SPACING * 0.25 / clip.frame_time) as i64;
            (f as i64 + rng.random_range(-j..=j)).clamp(lo as i64, hi as i64 - 1) as usize
        }
        None => rng.random_range(lo..hi),
    };
    let nominal = strength.nominal_impulse();
    let (band_lo, band_hi) = strength.band();
    let impulse =
        (nominal * rng.random_range(0.85..1.15)).clamp(band_lo, band_hi.min(nominal * 1.5));
    let yaw = rng.random_range(-DIRECTION_JITTER..DIRECTION_JITTER);
    let dir = glam::Quat::from_rotation_y(yaw) * direction.unit_force();
    Job {
        clip: ci,
        push: PushSpec {
            frame,
            exertion,
            impulse,
            direction: Vec3::new(dir.x, 0.0, dir.z).normalize(),
            duration: PUSH_DURATION,
        },
        strength,
        direction,
        seed: job_seed,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clips() -> Vec<BaseClip> {
        let c = |motion, frames| BaseClip {
            motion,
            frames,
            frame_time: 1.0 / 30.0,
        };
        vec![
            c(MotionType::Walk, 300),
            c(MotionType::Walk, 200),
            c(MotionType::Run, 300),
            c(MotionType::Run, 150),
            c(MotionType::Jump, 120),
            c(MotionType::Jump, 40), // too short: never used
        ]
    }

    #[test]
    fn sample_covers_every_subset_twice_from_different_clips() {
        let cfg = SimConfig::default();
        let jobs = plan(&clips(), Preset::Sample, 7, &cfg);
        assert_eq!(jobs.len(), 3 * 48 * 2);
        for pair in jobs.chunks(2) {
            assert_eq!(pair[0].strength, pair[1].strength);
            assert_eq!(pair[0].direction, pair[1].direction);
            let motions = (clips()[pair[0].clip].motion, clips()[pair[1].clip].motion);
            assert_eq!(motions.0, motions.1);
            // The jump type has one usable clip only, so its pairs repeat it.
            if motions.0 != MotionType::Jump {
                assert_ne!(pair[0].clip, pair[1].clip);
            }
        }
        for j in &jobs {
            assert_eq!(j.push.direction_bin(), j.direction, "jitter left the bin");
            assert_eq!(j.push.strength(70.0), j.strength, "jitter left the band");
            assert_ne!(j.clip, 5);
        }
        assert_eq!(jobs, plan(&clips(), Preset::Sample, 7, &cfg));
        assert_ne!(jobs, plan(&clips(), Preset::Sample, 8, &cfg));
    }

    #[test]
    fn full_uses_every_push_time() {
        let cfg = SimConfig::default();
        let jobs = plan(&clips(), Preset::Full, 1, &cfg);
        let times: usize = clips().iter().map(|c| push_times(c, &cfg).len()).sum();
        assert_eq!(jobs.len(), times * 48);
    }
}
