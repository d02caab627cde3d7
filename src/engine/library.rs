//! The nominal future of streamed poses from the database's own unperturbed captures, motion
//! matching style: the frame of a capture whose pose, velocities and recent path are nearest
//! the character's now, and what that capture did next.
//!
//! A streamed character's future is unknown. Repeating its last cycle ([`super::nominal`])
//! needs a whole cycle of steady history (1.25 s and more for a walk), and constant velocities
//! freeze the pose within a few tenths of a second: on the evaluation's streamed queries, most
//! of which have well under a second of history, that future was 14–15 cm (MPJPE) from the
//! capture's own over 1.5 s. Captures of the same skeleton kind walking, running or jumping
//! at the same phase know better.
//!
//! The library holds every capture with no perturbation event (simulated windows and mined
//! pushes are reactions, not nominal motion), sampled at [`SAMPLE_RATE`] wherever at least
//! [`FUTURE_S`] seconds follow; a future longer than its capture goes on from the match of the
//! capture's last frame. A query compares one skeleton kind's rows ([`features`]: 40-odd floats
//! each; about 8,000 rows for the sample database's LAFAN1 kind) box by box: runs of [`BLOCK`]
//! consecutive rows of a clip under a bounding box, runs of [`SUPER`] boxes under another; the
//! nearest block of the nearest box first, then every box and block that could hold a nearer
//! row (the bounding-box search of game motion matching).

use std::collections::HashMap;

use glam::Vec3;
use rayon::prelude::*;

use super::Rig;
use super::blend;
use super::index::{ClipRecord, EventRecord, Index};
use crate::mocap::Clip;

/// Frames per second at which the captures are sampled.
pub const SAMPLE_RATE: f32 = 15.0;
/// Seconds of capture a row needs after it (a continuation longer than what follows its match
/// goes on from the match of the capture's last frame: [`continue_onto`]).
pub const FUTURE_S: f32 = 0.5;
/// Seconds back of the two past root positions in the features.
pub const PAST_S: [f32; 2] = [0.2, 0.4];

/// Consecutive rows of one clip under one bounding box.
const BLOCK: usize = 16;
/// Consecutive blocks under one bounding box of the second level.
const SUPER: usize = 8;

/// The rows of one skeleton kind.
#[derive(Clone, Debug, Default)]
struct Kind {
    width: usize,
    features: Vec<f32>,
    /// (clip position in the index, frame) of every row.
    rows: Vec<(u32, u32)>,
    /// Runs of at most [`BLOCK`] consecutive rows of one clip: (first row, end row), with the
    /// feature-wise minimum and maximum of their rows in `lo`/`hi` (`width` floats a block).
    blocks: Vec<(u32, u32)>,
    lo: Vec<f32>,
    hi: Vec<f32>,
    /// Runs of at most [`SUPER`] consecutive blocks (first block, end block), with their boxes'
    /// union in `super_lo`/`super_hi`.
    supers: Vec<(u32, u32)>,
    super_lo: Vec<f32>,
    super_hi: Vec<f32>,
}

/// Lanes of the distance sums: eight partial sums, so the compiler can keep them in one SIMD
/// register (a float sum in order cannot be vectorized).
const LANES: usize = 8;

/// Squared distance of two rows of features, or `None` once the sum so far is above `bound`:
/// the lanes' partial sums only grow (non-negative terms, each lane rounded in the same order),
/// so a row given up on is farther than `bound`, and a row summed to the end gets the value it
/// would have had with no bound.
fn distance2_within(a: &[f32], b: &[f32], bound: f32) -> Option<f32> {
    let (ac, ar) = a.as_chunks::<LANES>();
    let (bc, br) = b.as_chunks::<LANES>();
    let mut acc = [0.0f32; LANES];
    for (c, (x, y)) in ac.iter().zip(bc).enumerate() {
        for l in 0..LANES {
            let d = x[l] - y[l];
            acc[l] += d * d;
        }
        // Every other chunk: the check costs a horizontal sum.
        if c % 2 == 1 && acc.iter().sum::<f32>() > bound {
            return None;
        }
    }
    let rest: f32 = ar.iter().zip(br).map(|(x, y)| (x - y) * (x - y)).sum();
    Some(acc.iter().sum::<f32>() + rest)
}

/// Squared distance from `q` to the box `lo`..`hi`: no point of it is nearer.
fn box_distance2(q: &[f32], lo: &[f32], hi: &[f32]) -> f32 {
    let gap = |v: f32, l: f32, h: f32| {
        let e = (l - v).max(v - h).max(0.0);
        e * e
    };
    let (qc, qr) = q.as_chunks::<LANES>();
    let (lc, lr) = lo.as_chunks::<LANES>();
    let (hc, hr) = hi.as_chunks::<LANES>();
    let mut acc = [0.0f32; LANES];
    for ((v, l), h) in qc.iter().zip(lc).zip(hc) {
        for i in 0..LANES {
            acc[i] += gap(v[i], l[i], h[i]);
        }
    }
    let rest: f32 = qr
        .iter()
        .zip(lr.iter().zip(hr))
        .map(|(v, (l, h))| gap(*v, *l, *h))
        .sum();
    acc.iter().sum::<f32>() + rest
}

impl Kind {
    /// Closes the blocks over the rows (after every row is in).
    fn bound(&mut self) {
        let w = self.width;
        let mut start = 0;
        while start < self.rows.len() {
            let clip = self.rows[start].0;
            let mut end = start + 1;
            while end < self.rows.len() && end - start < BLOCK && self.rows[end].0 == clip {
                end += 1;
            }
            let (mut lo, mut hi) = (vec![f32::INFINITY; w], vec![f32::NEG_INFINITY; w]);
            for x in self.features[start * w..end * w].chunks_exact(w) {
                for (i, v) in x.iter().enumerate() {
                    lo[i] = lo[i].min(*v);
                    hi[i] = hi[i].max(*v);
                }
            }
            self.blocks.push((start as u32, end as u32));
            self.lo.extend(lo);
            self.hi.extend(hi);
            start = end;
        }
        for first in (0..self.blocks.len()).step_by(SUPER) {
            let end = (first + SUPER).min(self.blocks.len());
            let (mut lo, mut hi) = (vec![f32::INFINITY; w], vec![f32::NEG_INFINITY; w]);
            for b in first..end {
                for i in 0..w {
                    lo[i] = lo[i].min(self.lo[b * w + i]);
                    hi[i] = hi[i].max(self.hi[b * w + i]);
                }
            }
            self.supers.push((first as u32, end as u32));
            self.super_lo.extend(lo);
            self.super_hi.extend(hi);
        }
    }
}

/// Every unperturbed capture's sampled frames, per skeleton kind.
#[derive(Clone, Debug, Default)]
pub struct Library {
    kinds: HashMap<String, Kind>,
}

/// A match: the capture (position in the index) and its frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Match {
    pub clip: usize,
    pub frame: usize,
}

/// The features of `clip` at frame `f`: [`super::features::pose_features_with`] and the root's
/// horizontal position [`PAST_S`] seconds before, in the heading frame at `f` (clamped to the
/// clip's first frame). Empty for a clip of one frame.
pub fn features(rig: &Rig, clip: &Clip, f: usize) -> Vec<f32> {
    let Some((mut out, h)) = super::features::pose_features_heading(rig, clip, f) else {
        return Vec::new();
    };
    let f = f.clamp(1, clip.frames() - 1);
    for s in PAST_S {
        let back = f.saturating_sub((s / clip.frame_time).round() as usize);
        let d = clip.root_translation[back] - clip.root_translation[f];
        let d = h.to_local_dir(Vec3::new(d.x, 0.0, d.z));
        out.extend([d.x, d.z]);
    }
    out
}

impl Library {
    /// Samples every clip of `clips` that no event of `events` lies on.
    pub fn build(
        clips: &[ClipRecord],
        events: &[EventRecord],
        rigs: &[std::sync::Arc<Rig>],
    ) -> Self {
        let mut perturbed = vec![false; clips.len()];
        for e in events {
            perturbed[e.clip] = true;
        }
        let sampled: Vec<(usize, Vec<(usize, Vec<f32>)>)> = clips
            .par_iter()
            .enumerate()
            .filter(|(i, _)| !perturbed[*i])
            .map(|(i, rec)| {
                let c = &rec.clip;
                let dt = c.frame_time;
                let step = ((1.0 / (SAMPLE_RATE * dt)).round() as usize).max(1);
                let future = (FUTURE_S / dt).ceil() as usize + 1;
                let first = (PAST_S[1] / dt).round() as usize;
                let rows = (first.max(1)..c.frames().saturating_sub(future))
                    .step_by(step)
                    .map(|f| (f, features(&rigs[i], c, f)))
                    .filter(|(_, x)| !x.is_empty() && x.iter().all(|v| v.is_finite()))
                    .collect();
                (i, rows)
            })
            .collect();
        let mut kinds: HashMap<String, Kind> = HashMap::new();
        for (i, rows) in sampled {
            for (f, x) in rows {
                let k = kinds.entry(clips[i].topology.clone()).or_default();
                if k.rows.is_empty() {
                    k.width = x.len();
                }
                if x.len() != k.width {
                    continue;
                }
                k.features.extend_from_slice(&x);
                k.rows.push((i as u32, f as u32));
            }
        }
        for k in kinds.values_mut() {
            k.bound();
        }
        Self { kinds }
    }

    /// Rows of skeleton kind `topology` (0 for an unknown kind).
    pub fn rows(&self, topology: &str) -> usize {
        self.kinds.get(topology).map_or(0, |k| k.rows.len())
    }

    /// Heap bytes held.
    pub fn heap_bytes(&self) -> usize {
        self.kinds
            .values()
            .map(|k| (k.features.len() + k.lo.len() + k.hi.len()) * 4 + k.rows.len() * 8)
            .sum()
    }

    /// The row of kind `topology` nearest `q` ([`features`]), over clips `exclude` lets through.
    pub fn nearest(
        &self,
        topology: &str,
        q: &[f32],
        exclude: &(dyn Fn(usize) -> bool + Sync),
    ) -> Option<Match> {
        let k = self.kinds.get(topology)?;
        if q.len() != k.width || k.width == 0 {
            return None;
        }
        let w = k.width;
        let block_bound =
            |b: usize| box_distance2(q, &k.lo[b * w..(b + 1) * w], &k.hi[b * w..(b + 1) * w]);
        let allowed = |b: usize| !exclude(k.rows[k.blocks[b].0 as usize].0 as usize);
        // Rows of block `b` nearer than the best so far (ties: the first row).
        let scan = |b: usize, best: &mut Option<(f32, usize)>| {
            let (start, end) = k.blocks[b];
            for r in start as usize..end as usize {
                let bound = best.map_or(f32::INFINITY, |(bd, _)| bd);
                let Some(d) = distance2_within(&k.features[r * w..(r + 1) * w], q, bound) else {
                    continue;
                };
                if best.is_none_or(|(bd, br)| d < bd || (d == bd && r < br)) {
                    *best = Some((d, r));
                }
            }
        };
        // Every second-level box's least possible distance. The nearest block of the nearest
        // box is compared first; then a box (or block) whose bound is above the best row so far
        // holds no nearer row.
        let supers: Vec<f32> = (0..k.supers.len())
            .map(|s| {
                box_distance2(
                    q,
                    &k.super_lo[s * w..(s + 1) * w],
                    &k.super_hi[s * w..(s + 1) * w],
                )
            })
            .collect();
        let mut best: Option<(f32, usize)> = None;
        let mut seeded = None;
        if let Some(s) = (0..supers.len()).min_by(|&a, &b| supers[a].total_cmp(&supers[b])) {
            let (first, end) = k.supers[s];
            if let Some((_, b)) = (first as usize..end as usize)
                .filter(|&b| allowed(b))
                .map(|b| (block_bound(b), b))
                .min_by(|a, b| a.0.total_cmp(&b.0))
            {
                scan(b, &mut best);
                seeded = Some(b);
            }
        }
        for (s, bound) in supers.iter().enumerate() {
            if best.is_some_and(|(d, _)| *bound > d) {
                continue;
            }
            let (first, end) = k.supers[s];
            for b in first as usize..end as usize {
                if Some(b) != seeded && best.is_none_or(|(d, _)| block_bound(b) <= d) && allowed(b)
                {
                    scan(b, &mut best);
                }
            }
        }
        best.map(|(_, r)| Match {
            clip: k.rows[r].0 as usize,
            frame: k.rows[r].1 as usize,
        })
    }
}

/// `motion` up to frame `p`, followed by `frames` frames of what the library's capture `m` did
/// after its matched frame: resampled at `motion`'s frame time, moved, turned and scaled (by
/// leg length) onto the character, and inertialized from the two frames before with
/// `half_life` (s). A capture that ends first is followed by the match of its last frame
/// ([`Library::nearest`] over the clips `exclude` lets through), as motion matching searches
/// again when the clip it plays runs out; with no match left, constant velocities
/// ([`super::predict::extrapolate_onto`]). `rig` is `motion`'s skeleton's; `m` a match of
/// `index.library` for kind `topology`.
#[allow(clippy::too_many_arguments)]
pub fn continue_onto(
    index: &Index,
    motion: Clip,
    p: usize,
    frames: usize,
    rig: &Rig,
    topology: &str,
    m: Match,
    exclude: &(dyn Fn(usize) -> bool + Sync),
    half_life: f32,
) -> Clip {
    let dt = motion.frame_time;
    let j = motion.joints();
    let mut out = motion;
    out.root_translation.truncate(p + 1);
    out.rotations.truncate((p + 1) * j);
    out.translations = None;
    let (mut at, mut left, mut next) = (p, frames, Some(m));
    while left > 0 {
        let Some(m) = next else {
            return super::predict::extrapolate_onto(out, left, 0.3);
        };
        let src = &index.clips[m.clip].clip;
        let t0 = m.frame as f32 * src.frame_time;
        // Frames of the capture after the match at the character's rate (≥ 1).
        let has = (((src.duration() - t0) / dt + 1e-3) as usize).max(1);
        let take = left.min(has);
        let mut target = blend::resample_clip(src, t0, dt, take + 1);
        target.skeleton = out.skeleton.clone();
        let character = super::heading_with(&rig.heading, &out, at);
        let scale = rig.leg_length / index.rigs[m.clip].leg_length.max(1e-3);
        blend::align_with(&rig.heading, &mut target, character, scale);
        let pf = at.saturating_sub(1);
        let target = blend::inertialize_onto(
            (out.frame_rotations(pf), out.root_translation[pf]),
            (out.frame_rotations(at), out.root_translation[at]),
            target,
            half_life,
        );
        out.root_translation
            .extend_from_slice(&target.root_translation[1..]);
        out.rotations.extend_from_slice(&target.rotations[j..]);
        at += take;
        left -= take;
        if left > 0 {
            let q = features(rig, &out, at);
            next = index.library.nearest(topology, &q, exclude);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bounded_distance_gives_up_only_on_rows_farther_than_its_bound() {
        // Rows of the library's width (40-odd floats: five chunks and a rest).
        let mut x = 12345u32;
        let mut next = || {
            x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (x >> 8) as f32 / (1 << 24) as f32 - 0.5
        };
        let (mut gave_up, mut kept) = (0, 0);
        for _ in 0..500 {
            let a: Vec<f32> = (0..43).map(|_| next()).collect();
            let b: Vec<f32> = (0..43).map(|_| next()).collect();
            let full = distance2_within(&a, &b, f32::INFINITY).unwrap();
            let plain: f32 = a.iter().zip(&b).map(|(x, y)| (x - y) * (x - y)).sum();
            assert!(
                (full - plain).abs() <= 1e-5 * plain,
                "{full} against {plain}"
            );
            for bound in [0.25 * full, 0.9 * full, full, 1.1 * full] {
                match distance2_within(&a, &b, bound) {
                    None => {
                        assert!(full > bound, "gave up on {full} under the bound {bound}");
                        gave_up += 1;
                    }
                    Some(d) => {
                        assert_eq!(d, full, "bound {bound}");
                        kept += 1;
                    }
                }
            }
        }
        assert!(
            gave_up > 100 && kept > 1000,
            "{gave_up} given up, {kept} kept"
        );
    }
}
