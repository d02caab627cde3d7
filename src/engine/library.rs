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
//! each; about 8,000 rows for the sample database's LAFAN1 kind) box by box: runs of `BLOCK`
//! consecutive rows of a clip under a bounding box, runs of `SUPER` boxes under another; boxes
//! and blocks nearest first, until the next one's least possible distance is beyond the best row
//! found (the bounding-box search of game motion matching).
//!
//! Several captures often match the present about as well and part ways within a second. The
//! match is chosen among the nearest rows of [`super::PredictConfig::library_consensus`]
//! different captures: the one whose next second agrees best with the others' ([`consensus`]),
//! a minimum-risk choice that is still one capture (held out: ours 9.18 → 8.94 cm MPJPE, at
//! ~6 % more instructions a push for the wider search; each row's next second is stored with
//! it, so the choice reads the candidates' futures instead of posing their captures).
//!
//! A body of another size than the kind's captures (a client's child, a kind scaled to a
//! session's height) is compared with them by Froude number (`froude_scale`: lengths by the
//! leg ratio, velocities by its square root) and follows its match at its own pace
//! ([`froude_rate`]): a 5-year-old's walk matches an adult's walk, not an adult's shuffle.
//!
//! A client that plans its character's path (`Perturb.intended_path`, a game's locomotion
//! controller) is matched as games match a controller's trajectory: each row is kept a second
//! time with the capture's root displacement [`PLAN_S`] ahead appended ([`planned_features`]),
//! and the query appends the path's. A path that turns or stops then finds a capture that turns
//! or stops there, whose legs step as the root moves (on the evaluation's streamed queries with
//! the base capture's path: MPJPE 9.25 → 8.79 cm, foot skate 63.3 → 61.3 cm, held out).

use std::borrow::Cow;
use std::collections::HashMap;

use glam::Vec3;
use rayon::prelude::*;

use super::Rig;
use super::blend;
use super::index::{ClipRecord, EventRecord, Index};
use super::nominal::{PathPoint, path_at};
use crate::mocap::Clip;
use crate::mocap::kinematics::Heading;

/// Frames per second at which the captures are sampled.
pub const SAMPLE_RATE: f32 = 15.0;
/// Seconds of capture a row needs after it (a continuation longer than what follows its match
/// goes on from the match of the capture's last frame: [`continue_onto`]).
pub const FUTURE_S: f32 = 0.5;
/// Seconds back of the two past root positions in the features.
pub const PAST_S: [f32; 2] = [0.2, 0.4];
/// Seconds ahead of the two future root positions in the features of a character whose path
/// is planned ([`planned_features`]); within [`FUTURE_S`], which every row has after it.
pub const PLAN_S: [f32; 2] = [0.25, 0.5];

/// Consecutive rows of one clip under one bounding box.
const BLOCK: usize = 16;
/// Consecutive blocks under one bounding box of the second level.
const SUPER: usize = 8;
/// Principal axes a row's lower bound reads ([`Kind::principal_axes`]): one lane chunk.
const PROJECTED: usize = 8;

/// The rows of one skeleton kind.
#[derive(Clone, Debug, Default)]
struct Kind {
    width: usize,
    /// The leg length (m) every row is scaled to ([`froude_scale`]): the median of its captures'.
    leg: f32,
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
    /// The rows' mean (`width` floats) and their first [`PROJECTED`] principal axes (most
    /// variance first, `width` floats each), every row's coordinates on those axes
    /// ([`PROJECTED`] floats a row), and the largest distance of a row from the mean.
    mean: Vec<f32>,
    axes: Vec<f32>,
    projected: Vec<f32>,
    radius: f32,
    /// Every row's [`ahead_of`] (the same number of floats a row), so a choice among candidates
    /// reads them instead of posing each candidate's capture again. Empty (computed per push)
    /// for planned rows, which [`consensus`] does not compare, and for a kind whose rows gave
    /// descriptors of different lengths.
    ahead: Vec<f32>,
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
    /// `x`'s coordinates on the principal axes, from the mean, into `out` (zeros past the
    /// axes there are).
    fn project(&self, x: &[f32], out: &mut [f32; PROJECTED]) {
        let w = self.width;
        *out = [0.0; PROJECTED];
        for (o, axis) in out.iter_mut().zip(self.axes.chunks_exact(w)) {
            *o = axis
                .iter()
                .zip(x.iter().zip(&self.mean))
                .map(|(a, (v, m))| a * (v - m))
                .sum();
        }
    }

    /// The mean, the principal axes and the rows' coordinates on them (after every row is in):
    /// an orthonormal projection only shortens distances, so a row's distance on the first axes
    /// bounds its whole distance from below, and the first axes carry most of it.
    fn principal_axes(&mut self) {
        let (w, n) = (self.width, self.rows.len());
        if n == 0 || w == 0 {
            return;
        }
        let mut mean = vec![0.0f64; w];
        for x in self.features.chunks_exact(w) {
            for (m, v) in mean.iter_mut().zip(x) {
                *m += *v as f64;
            }
        }
        mean.iter_mut().for_each(|m| *m /= n as f64);
        let mut cov = nalgebra::DMatrix::<f64>::zeros(w, w);
        let mut d = vec![0.0f64; w];
        for x in self.features.chunks_exact(w) {
            for i in 0..w {
                d[i] = x[i] as f64 - mean[i];
            }
            for i in 0..w {
                for j in i..w {
                    cov[(i, j)] += d[i] * d[j];
                }
            }
        }
        for i in 0..w {
            for j in 0..i {
                cov[(i, j)] = cov[(j, i)];
            }
        }
        let eig = nalgebra::SymmetricEigen::new(cov);
        let mut order: Vec<usize> = (0..w).collect();
        order.sort_by(|&a, &b| {
            eig.eigenvalues[b]
                .total_cmp(&eig.eigenvalues[a])
                .then(a.cmp(&b))
        });
        self.mean = mean.iter().map(|m| *m as f32).collect();
        self.axes = order
            .iter()
            .take(PROJECTED.min(w))
            .flat_map(|&k| {
                eig.eigenvectors
                    .column(k)
                    .iter()
                    .map(|v| *v as f32)
                    .collect::<Vec<_>>()
            })
            .collect();
        let mut p = [0.0f32; PROJECTED];
        let mut projected = Vec::with_capacity(n * PROJECTED);
        let mut radius = 0.0f32;
        for x in self.features.chunks_exact(w) {
            self.project(x, &mut p);
            projected.extend_from_slice(&p);
            let r2: f32 = x
                .iter()
                .zip(&self.mean)
                .map(|(v, m)| (v - m) * (v - m))
                .sum();
            radius = radius.max(r2.sqrt());
        }
        self.projected = projected;
        self.radius = radius;
    }

    /// Closes the blocks over the rows (after every row is in).
    fn bound(&mut self) {
        self.principal_axes();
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

/// Features ([`features`], [`planned_features`]) of a body whose legs are `s` times shorter
/// than the kind's reference, as a body of the reference's size moving alike would have them:
/// dynamically similar gaits (equal Froude number v²/gℓ) have lengths in proportion to the legs
/// and velocities, and displacements over a fixed time, in proportion to their square root. A
/// child's walk at 1.1 m/s on legs of 0.5 m is an adult's at 1.5 m/s on legs of 0.9 m, not an
/// adult's at 1.1 m/s (nor at 2.0 m/s). The layout: the root's velocity, then position and
/// velocity of each of `joints` feature joints, then displacements. An `s` within
/// [`SAME_SIZE`] of 1 leaves them as they are, bit for bit.
fn froude_scale(x: &mut [f32], joints: usize, s: f32) {
    if (s - 1.0).abs() <= SAME_SIZE || x.len() < 3 + 6 * joints {
        return;
    }
    let v = s.sqrt();
    x[..3].iter_mut().for_each(|a| *a *= v);
    for k in 0..joints {
        x[3 + 6 * k..6 + 6 * k].iter_mut().for_each(|a| *a *= s);
        x[6 + 6 * k..9 + 6 * k].iter_mut().for_each(|a| *a *= v);
    }
    x[3 + 6 * joints..].iter_mut().for_each(|a| *a *= v);
}

/// The rate at which a capture of a body with legs `from` m long plays for one with legs `to`
/// m long moving alike (equal Froude number): times scale with the square root of the legs, so
/// a child's steps come quicker than the adult capture's it follows.
pub fn froude_rate(from: f32, to: f32) -> f32 {
    if from <= 0.0 || to <= 0.0 || (from / to - 1.0).abs() <= SAME_SIZE {
        1.0
    } else {
        (from / to).sqrt()
    }
}

/// Legs whose lengths differ by less than this fraction are of one size: the same skeleton in
/// two files gives leg lengths a few parts in 10⁷ apart (their rest poses posed in floats), and
/// a body 0.1 % larger moves as its twin does.
const SAME_SIZE: f32 = 1e-3;

/// Every unperturbed capture's sampled frames, per skeleton kind.
#[derive(Clone, Debug, Default)]
pub struct Library {
    kinds: HashMap<String, Kind>,
    /// The same rows with the root's displacement [`PLAN_S`] ahead appended
    /// ([`planned_features`]), for characters whose client plans the path.
    planned: HashMap<String, Kind>,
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
    past_path(&mut out, clip, f, h);
    out
}

/// [`features`] and the root's horizontal displacement [`PLAN_S`] seconds ahead, in the
/// heading frame at `f`: `ahead(t)` (world frame, from the root at `f`). Motion matching with
/// the controller's trajectory: a character whose path turns or stops is matched with a capture
/// that turns or stops there.
pub fn planned_features(rig: &Rig, clip: &Clip, f: usize, ahead: impl Fn(f32) -> Vec3) -> Vec<f32> {
    let Some((mut out, h)) = super::features::pose_features_heading(rig, clip, f) else {
        return Vec::new();
    };
    past_path(&mut out, clip, f, h);
    plan_ahead(&mut out, h, ahead);
    out
}

/// Appends `ahead(t)` (world frame) at [`PLAN_S`], horizontal, in the heading frame `h`.
fn plan_ahead(out: &mut Vec<f32>, h: Heading, ahead: impl Fn(f32) -> Vec3) {
    for t in PLAN_S {
        let d = h.to_local_dir(ahead(t).with_y(0.0));
        out.extend([d.x, d.z]);
    }
}

/// Appends the root's horizontal position [`PAST_S`] seconds before frame `f` (clamped to the
/// clip's first frame) in the heading frame `h` at `f`.
fn past_path(out: &mut Vec<f32>, clip: &Clip, f: usize, h: Heading) {
    let f = f.clamp(1, clip.frames() - 1);
    for s in PAST_S {
        let back = f.saturating_sub((s / clip.frame_time).round() as usize);
        let d = clip.root_translation[back] - clip.root_translation[f];
        let d = h.to_local_dir(Vec3::new(d.x, 0.0, d.z));
        out.extend([d.x, d.z]);
    }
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
        // Each kind's reference leg: the median of its sampled captures'.
        let mut legs: HashMap<&str, Vec<f32>> = HashMap::new();
        for (i, rec) in clips.iter().enumerate() {
            if !perturbed[i] && rigs[i].leg_length > 0.0 {
                legs.entry(rec.topology.as_str())
                    .or_default()
                    .push(rigs[i].leg_length);
            }
        }
        let legs: HashMap<&str, f32> = legs
            .into_iter()
            .map(|(t, mut l)| {
                l.sort_by(f32::total_cmp);
                (t, l[l.len() / 2])
            })
            .collect();
        // Per clip, its rows: frame, features, planned features.
        type Rows = Vec<(usize, Vec<f32>, Vec<f32>)>;
        let sampled: Vec<(usize, Rows)> = clips
            .par_iter()
            .enumerate()
            .filter(|(i, _)| !perturbed[*i])
            .map(|(i, rec)| {
                let c = &rec.clip;
                let dt = c.frame_time;
                let step = ((1.0 / (SAMPLE_RATE * dt)).round() as usize).max(1);
                let future = (FUTURE_S / dt).ceil() as usize + 1;
                let first = (PAST_S[1] / dt).round() as usize;
                let joints = rigs[i].feature_joints.len();
                let scale = legs
                    .get(rec.topology.as_str())
                    .map_or(1.0, |l| l / rigs[i].leg_length);
                let rows = (first.max(1)..c.frames().saturating_sub(future))
                    .step_by(step)
                    .filter_map(|f| {
                        // [`features`], and [`planned_features`] with the capture's own path.
                        let (mut x, h) = super::features::pose_features_heading(&rigs[i], c, f)?;
                        past_path(&mut x, c, f, h);
                        let mut y = x.clone();
                        plan_ahead(&mut y, h, |t| {
                            let g = (f + (t / dt).round() as usize).min(c.frames() - 1);
                            c.root_translation[g] - c.root_translation[f]
                        });
                        froude_scale(&mut x, joints, scale);
                        froude_scale(&mut y, joints, scale);
                        y.iter().all(|v| v.is_finite()).then_some((f, x, y))
                    })
                    .collect();
                (i, rows)
            })
            .collect();
        let mut kinds: HashMap<String, Kind> = HashMap::new();
        let mut planned: HashMap<String, Kind> = HashMap::new();
        for (i, rows) in sampled {
            for (f, x, y) in rows {
                for (map, x) in [(&mut kinds, x), (&mut planned, y)] {
                    let k = map.entry(clips[i].topology.clone()).or_default();
                    if k.rows.is_empty() {
                        k.width = x.len();
                        k.leg = legs.get(clips[i].topology.as_str()).copied().unwrap_or(0.0);
                    }
                    if x.len() != k.width {
                        continue;
                    }
                    k.features.extend_from_slice(&x);
                    k.rows.push((i as u32, f as u32));
                }
            }
        }
        for k in kinds.values_mut().chain(planned.values_mut()) {
            k.bound();
        }
        for k in kinds.values_mut() {
            // Rows are in order of clip and frame (`Kind::ahead_of` searches them so).
            debug_assert!(k.rows.windows(2).all(|w| w[0] < w[1]));
            let ahead: Vec<Vec<f32>> = k
                .rows
                .par_iter()
                .map(|&(c, f)| ahead_in(&clips[c as usize].clip, &rigs[c as usize], f as usize))
                .collect();
            let width = ahead.first().map_or(0, Vec::len);
            if ahead.iter().all(|a| a.len() == width) {
                k.ahead = ahead.concat();
            }
        }
        Self { kinds, planned }
    }

    /// Rows of skeleton kind `topology` (0 for an unknown kind).
    pub fn rows(&self, topology: &str) -> usize {
        self.kinds.get(topology).map_or(0, |k| k.rows.len())
    }

    /// Heap bytes held.
    pub fn heap_bytes(&self) -> usize {
        self.kinds
            .values()
            .chain(self.planned.values())
            .map(|k| {
                (k.features.len()
                    + k.lo.len()
                    + k.hi.len()
                    + k.projected.len()
                    + k.axes.len()
                    + k.ahead.len())
                    * 4
                    + k.rows.len() * 8
            })
            .sum()
    }

    /// The row of kind `topology` nearest `q` ([`features`]), over clips `exclude` lets through.
    pub fn nearest(
        &self,
        topology: &str,
        q: &[f32],
        exclude: &(dyn Fn(usize) -> bool + Sync),
    ) -> Option<Match> {
        self.kinds.get(topology)?.nearest(q, exclude)
    }

    /// The match for frame `f` of `clip` (of kind `topology`, rig `rig`): by [`features`], or
    /// with `plan` by [`planned_features`].
    pub fn match_frame(
        &self,
        topology: &str,
        rig: &Rig,
        clip: &Clip,
        f: usize,
        plan: Option<Plan>,
        exclude: &(dyn Fn(usize) -> bool + Sync),
    ) -> Option<Match> {
        let near = self.match_frame_k(topology, rig, clip, f, plan, 1, exclude);
        near.first().map(|&(_, m)| m)
    }

    /// [`Library::match_frame`]'s `n` nearest rows of `n` different clips: (squared distance,
    /// match), nearest first.
    #[allow(clippy::too_many_arguments)]
    pub fn match_frame_k(
        &self,
        topology: &str,
        rig: &Rig,
        clip: &Clip,
        f: usize,
        plan: Option<Plan>,
        n: usize,
        exclude: &(dyn Fn(usize) -> bool + Sync),
    ) -> Vec<(f32, Match)> {
        let (kinds, mut q) = match plan {
            Some(plan) => (&self.planned, plan.features(rig, clip, f)),
            None => (&self.kinds, features(rig, clip, f)),
        };
        kinds.get(topology).map_or_else(Vec::new, |k| {
            if k.leg > 0.0 && rig.leg_length > 0.0 {
                froude_scale(&mut q, rig.feature_joints.len(), k.leg / rig.leg_length);
            }
            k.nearest_k(&q, n, exclude)
                .into_iter()
                .map(|(d, r)| (d, k.row(r)))
                .collect()
        })
    }
}

impl Kind {
    /// The row nearest `q`, over clips `exclude` lets through.
    fn nearest(&self, q: &[f32], exclude: &(dyn Fn(usize) -> bool + Sync)) -> Option<Match> {
        self.nearest_k(q, 1, exclude)
            .first()
            .map(|&(_, r)| self.row(r))
    }

    /// The stored [`ahead_of`] of match `m`, when `m` is one of this kind's rows (rows are in
    /// order of clip and frame).
    fn ahead_of(&self, m: Match) -> Option<&[f32]> {
        if self.ahead.is_empty() {
            return None;
        }
        let w = self.ahead.len() / self.rows.len();
        let r = self
            .rows
            .binary_search(&(m.clip as u32, m.frame as u32))
            .ok()?;
        Some(&self.ahead[r * w..(r + 1) * w])
    }

    /// Row `r` as a match.
    fn row(&self, r: usize) -> Match {
        Match {
            clip: self.rows[r].0 as usize,
            frame: self.rows[r].1 as usize,
        }
    }

    /// The `n` rows nearest `q` of `n` different clips, over clips `exclude` lets through:
    /// (squared distance, row), nearest first (ties: the first row).
    fn nearest_k(
        &self,
        q: &[f32],
        n: usize,
        exclude: &(dyn Fn(usize) -> bool + Sync),
    ) -> Vec<(f32, usize)> {
        let k = self;
        if q.len() != k.width || k.width == 0 || n == 0 {
            return Vec::new();
        }
        let w = k.width;
        let block_bound =
            |b: usize| box_distance2(q, &k.lo[b * w..(b + 1) * w], &k.hi[b * w..(b + 1) * w]);
        let allowed = |b: usize| !exclude(k.rows[k.blocks[b].0 as usize].0 as usize);
        // The query on the principal axes, and how far rounding can move a distance there: a
        // coordinate is a dot product of `width` terms in f32, off by well under 1e-5 of the
        // vector's length (the row's and the query's from the mean), so 1e-4 of their sum is a
        // wide margin.
        let mut qp = [0.0f32; PROJECTED];
        k.project(q, &mut qp);
        let q_radius = q
            .iter()
            .zip(&k.mean)
            .map(|(v, m)| (v - m) * (v - m))
            .sum::<f32>()
            .sqrt();
        let margin = 1e-4 * (k.radius + q_radius);
        // What a row's squared distance on the first axes must exceed for the row to be surely
        // farther than `bound`: that distance, less the margin, is then beyond it (√s − margin >
        // √bound, squared). Infinite for an infinite bound: no row is beyond it.
        let surely_beyond = |bound: f32| {
            let t = margin + bound.sqrt();
            t * t
        };
        // True when row `r`'s squared distance on the first axes exceeds `threshold`.
        let beyond = |r: usize, threshold: f32| {
            let p = &k.projected[r * PROJECTED..(r + 1) * PROJECTED];
            let mut acc = [0.0f32; PROJECTED];
            for i in 0..PROJECTED {
                let d = p[i] - qp[i];
                acc[i] = d * d;
            }
            acc.iter().sum::<f32>() > threshold
        };
        // What a row must beat to enter: the `n`-th best so far (none yet: anything).
        let worst = |best: &[(f32, usize)]| {
            if best.len() < n {
                f32::INFINITY
            } else {
                best[n - 1].0
            }
        };
        // What a row of clip `clip` must beat: that clip's row among the best, when it has one
        // (a clip keeps one row), else the `n`-th best.
        let bound_for = |best: &[(f32, usize)], clip: u32| {
            best.iter()
                .find(|&&(_, br)| k.rows[br].0 == clip)
                .map_or_else(|| worst(best), |&(bd, _)| bd)
        };
        // Rows of block `b` among the best so far, at most one a clip (a clip's nearer row, or
        // its first on a tie, replaces its other).
        let scan = |b: usize, best: &mut Vec<(f32, usize)>| {
            let (start, end) = k.blocks[b];
            let clip = k.rows[start as usize].0;
            // The bound and its threshold on the first axes, which change only when a row
            // enters the best.
            let limits = |best: &[(f32, usize)]| {
                let bound = bound_for(best, clip);
                (bound, surely_beyond(bound))
            };
            let (mut bound, mut threshold) = limits(best);
            for r in start as usize..end as usize {
                if beyond(r, threshold) {
                    continue;
                }
                let Some(d) = distance2_within(&k.features[r * w..(r + 1) * w], q, bound) else {
                    continue;
                };
                let better = |&(bd, br): &(f32, usize)| d < bd || (d == bd && r < br);
                if let Some(i) = best.iter().position(|&(_, br)| k.rows[br].0 == clip) {
                    if !better(&best[i]) {
                        continue;
                    }
                    best.remove(i);
                } else if best.len() == n && !better(&best[n - 1]) {
                    continue;
                }
                let at = best.iter().position(&better).unwrap_or(best.len());
                best.insert(at, (d, r));
                best.truncate(n);
                (bound, threshold) = limits(best);
            }
        };
        // Every second-level box's least possible distance.
        let supers: Vec<f32> = (0..k.supers.len())
            .map(|s| {
                box_distance2(
                    q,
                    &k.super_lo[s * w..(s + 1) * w],
                    &k.super_hi[s * w..(s + 1) * w],
                )
            })
            .collect();
        // Nearest first, box by box and block by block: the bound tightens soonest, and once a
        // box's least possible distance is above it, so is every later box's.
        let mut order: Vec<usize> = (0..supers.len()).collect();
        order.sort_unstable_by(|&a, &b| supers[a].total_cmp(&supers[b]).then(a.cmp(&b)));
        let mut best: Vec<(f32, usize)> = Vec::with_capacity(n + 1);
        let mut blocks: Vec<(f32, usize)> = Vec::with_capacity(SUPER);
        for s in order {
            if supers[s] > worst(&best) {
                break;
            }
            let (first, end) = k.supers[s];
            blocks.clear();
            blocks.extend(
                (first as usize..end as usize)
                    .filter(|&b| allowed(b))
                    .map(|b| (block_bound(b), b)),
            );
            blocks.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            for &(bound, b) in &blocks {
                if bound > worst(&best) {
                    break;
                }
                let clip = k.rows[k.blocks[b].0 as usize].0;
                if bound <= bound_for(&best, clip) {
                    scan(b, &mut best);
                }
            }
        }
        best
    }
}

/// A client's intended path, for matching ([`planned_features`]): its points, timed from the
/// push at frame `from` of the motion being continued, where the root stood at `now`.
#[derive(Clone, Copy, Debug)]
pub struct Plan<'a> {
    pub path: &'a [PathPoint],
    pub from: usize,
    pub now: Vec3,
}

impl Plan<'_> {
    /// The features of `clip` at frame `f` ([`planned_features`]), the path read from frame
    /// `f`'s time on.
    pub fn features(&self, rig: &Rig, clip: &Clip, f: usize) -> Vec<f32> {
        let t0 = f.saturating_sub(self.from) as f32 * clip.frame_time;
        let at = |t: f32| path_at(self.now, self.path, t);
        planned_features(rig, clip, f, |t| at(t0 + t) - at(t0))
    }
}

/// `motion` up to frame `p`, followed by `frames` frames of what the library's capture `m` did
/// after its matched frame: resampled at `motion`'s frame time, moved, turned and scaled (by
/// leg length) onto the character, and inertialized from the two frames before with
/// `half_life` (s). A capture that ends first is followed by the match of its last frame
/// ([`Library::nearest`] over the clips `exclude` lets through), as motion matching searches
/// again when the clip it plays runs out; with no match left, constant velocities
/// ([`super::predict::extrapolate_onto`]). `rig` is `motion`'s skeleton's; `m` a match of
/// `index.library` for kind `topology`, of its planned rows with `plan`.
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
    plan: Option<Plan>,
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
        // The capture's seconds a frame of the character's: faster for a smaller body.
        let src_dt = dt * froude_rate(index.rigs[m.clip].leg_length, rig.leg_length);
        // Frames of the capture after the match at the character's rate (≥ 1).
        let has = (((src.duration() - t0) / src_dt + 1e-3) as usize).max(1);
        let take = left.min(has);
        let mut target = blend::resample_clip(src, t0, src_dt, take + 1);
        target.skeleton = out.skeleton.clone();
        target.frame_time = dt;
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
            next = index
                .library
                .match_frame(topology, rig, &out, at, plan, exclude);
        }
    }
    out
}

/// Seconds after a match at which [`consensus`] compares what the candidates do next.
pub const CONSENSUS_S: [f32; 2] = [0.5, 1.0];

/// Where candidate `m`'s capture puts the feature joints (relative to its root) [`CONSENSUS_S`]
/// after its frame (its last frame, when it ends first), in its heading frame at the match:
/// the character's root-relative pose then, if that capture is what it does next.
fn ahead_of(index: &Index, m: Match) -> Cow<'_, [f32]> {
    let stored = index
        .library
        .kinds
        .get(&index.clips[m.clip].topology)
        .and_then(|k| k.ahead_of(m));
    match stored {
        Some(a) => Cow::Borrowed(a),
        None => Cow::Owned(ahead_in(
            &index.clips[m.clip].clip,
            &index.rigs[m.clip],
            m.frame,
        )),
    }
}

/// [`ahead_of`] frame `f` of `clip` (rig `rig`), computed.
fn ahead_in(clip: &Clip, rig: &Rig, f: usize) -> Vec<f32> {
    let Some((_, h)) = super::features::pose_features_heading(rig, clip, f) else {
        return Vec::new();
    };
    let mut out = Vec::with_capacity(CONSENSUS_S.len() * 3 * rig.feature_joints.len());
    for t in CONSENSUS_S {
        let g = (f + (t / clip.frame_time).round() as usize).min(clip.frames() - 1);
        let Some((x, hg)) = super::features::pose_features_heading(rig, clip, g) else {
            return Vec::new();
        };
        // Each feature joint's position (after the root's velocity, before its own velocity).
        for k in 0..rig.feature_joints.len() {
            let p = Vec3::from_slice(&x[3 + 6 * k..6 + 6 * k]);
            out.extend(h.to_local_dir(hg.to_world_dir(p)).to_array());
        }
    }
    out
}

/// Of `candidates` (squared feature distance, match; nearest first, [`Library::match_frame_k`]),
/// the one whose match and whose future agree best with the others: the least of its distance
/// plus `weight` times its future's mean squared distance from the others' (`ahead_of`).
/// Which of several captures that match the present the character's next second follows, the
/// present cannot tell; the one most like the rest is the least wrong on average (a minimum-risk
/// choice), and it is still one capture, not a mean of several. `None` for no candidate.
pub fn consensus(index: &Index, candidates: &[(f32, Match)], weight: f32) -> Option<Match> {
    let futures: Vec<Cow<[f32]>> = candidates
        .iter()
        .map(|&(_, m)| ahead_of(index, m))
        .collect();
    let n = candidates.len();
    (0..n)
        .filter(|&i| !futures[i].is_empty())
        .map(|i| {
            let others: Vec<f32> = (0..n)
                .filter(|&j| j != i && futures[j].len() == futures[i].len())
                .map(|j| super::features::distance2(&futures[i], &futures[j]))
                .collect();
            let spread = others.iter().sum::<f32>() / others.len().max(1) as f32;
            (candidates[i].0 + weight * spread, i)
        })
        .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
        .map(|(_, i)| candidates[i].1)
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

    #[test]
    fn a_rows_stored_future_is_found_by_its_clip_and_frame() {
        // Three clips sampled every third frame, each row's stored future its own row number.
        let mut kind = Kind::default();
        for clip in [0u32, 2, 5] {
            for f in (4..60u32).step_by(3) {
                let r = kind.rows.len() as f32;
                kind.rows.push((clip, f));
                kind.ahead.extend([r, -r]);
            }
        }
        for (r, &(clip, frame)) in kind.rows.iter().enumerate() {
            let m = Match {
                clip: clip as usize,
                frame: frame as usize,
            };
            assert_eq!(kind.ahead_of(m), Some(&[r as f32, -(r as f32)][..]));
        }
        // A frame between rows, a clip with no rows: computed instead.
        for (clip, frame) in [(0, 5), (1, 4), (5, 61)] {
            assert_eq!(kind.ahead_of(Match { clip, frame }), None);
        }
        kind.ahead.clear();
        assert_eq!(kind.ahead_of(Match { clip: 0, frame: 4 }), None);
    }

    #[test]
    fn every_row_is_stored_with_its_own_future_on_real_captures() {
        // Two LAFAN1 captures and a CMU one (two skeleton kinds): every row of the library
        // built on them finds, by its clip and frame, the future its own capture gives (the rows
        // and the stored futures line up, and no kind lost its store to a width mismatch).
        let dir = crate::mocap::data_dir().expect("shared mocap (set RECOIL_MOCAP_DIR)");
        use crate::labels::MotionType;
        let files = [
            ("lafan1/segments/walk1_subject1_walk2.bvh", MotionType::Walk),
            (
                "lafan1/segments/multipleActions1_subject1_run.bvh",
                MotionType::Run,
            ),
            ("cmu/walk/02_01.bvh", MotionType::Walk),
        ];
        let clips: Vec<ClipRecord> = files
            .iter()
            .enumerate()
            .map(|(i, (rel, motion))| {
                let mut clip = crate::mocap::bvh::read_file(dir.join(rel)).unwrap();
                clip.apply(&crate::mocap::LoadOptions::default());
                ClipRecord {
                    id: i as i64 + 1,
                    name: rel.to_string(),
                    topology: clip.skeleton.topology_id(),
                    motion: *motion,
                    clip: std::sync::Arc::new(clip),
                    mass: 70.0,
                    height: 1.75,
                }
            })
            .collect();
        let rigs: Vec<std::sync::Arc<Rig>> = clips
            .iter()
            .map(|c| std::sync::Arc::new(Rig::of(&c.clip.skeleton)))
            .collect();
        let library = Library::build(&clips, &[], &rigs);
        assert_eq!(library.kinds.len(), 2, "two skeleton kinds");
        for (topology, kind) in &library.kinds {
            assert!(kind.rows.len() > 20, "{topology}: {} rows", kind.rows.len());
            assert!(!kind.ahead.is_empty(), "{topology}: no stored futures");
            for &(c, f) in &kind.rows {
                let m = Match {
                    clip: c as usize,
                    frame: f as usize,
                };
                let computed = ahead_in(&clips[m.clip].clip, &rigs[m.clip], m.frame);
                assert!(!computed.is_empty());
                assert_eq!(
                    kind.ahead_of(m),
                    Some(&computed[..]),
                    "{}: frame {}",
                    clips[m.clip].name,
                    m.frame
                );
            }
        }
    }

    #[test]
    fn the_bounded_search_finds_the_nearest_row_a_full_scan_finds() {
        // Five "captures" of 44 features moving along smooth cycles (as poses do); clips 0 and
        // 4 are the same capture (exactly equal rows: ties go to the first row).
        let w = 44;
        let mut x = 777u32;
        let mut next = || {
            x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (x >> 8) as f32 / (1 << 24) as f32 - 0.5
        };
        let mut kind = Kind {
            width: w,
            ..Kind::default()
        };
        let phase: Vec<f32> = (0..w).map(|_| 6.0 * next()).collect();
        for clip in 0..5u32 {
            let speed = 0.05 + 0.02 * (clip % 4) as f32;
            for f in 0..400u32 {
                let t = f as f32 * speed;
                kind.features.extend((0..w).map(|i| {
                    (t + phase[i]).sin() * (1.0 + (i % 5) as f32 * 0.3) + (clip % 4) as f32 * 0.2
                }));
                kind.rows.push((clip, f));
            }
        }
        kind.bound();
        // The axes are orthonormal, the first carries the most.
        let axis = |k: usize| &kind.axes[k * w..(k + 1) * w];
        for a in 0..PROJECTED {
            for b in 0..PROJECTED {
                let dot: f32 = axis(a).iter().zip(axis(b)).map(|(x, y)| x * y).sum();
                let want = if a == b { 1.0 } else { 0.0 };
                assert!((dot - want).abs() < 1e-4, "axes {a}, {b}: {dot}");
            }
        }
        let lib = Library {
            kinds: HashMap::from([("k".to_string(), kind.clone())]),
            planned: HashMap::new(),
        };
        let full = |q: &[f32], exclude: &dyn Fn(usize) -> bool| {
            (0..kind.rows.len())
                .filter(|&r| !exclude(kind.rows[r].0 as usize))
                .map(|r| {
                    let row = &kind.features[r * w..(r + 1) * w];
                    (distance2_within(row, q, f32::INFINITY).unwrap(), r)
                })
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
                .map(|(_, r)| kind.rows[r])
        };
        let (mut ties, mut far) = (0, 0);
        for k in 0..300 {
            // A row itself (one in seven), a row with a little noise, or (one in three) a point
            // far from every row.
            let r = (k * 37) % kind.rows.len();
            let noise = if k % 3 == 0 { 2.0 } else { 0.02 };
            let row = &kind.features[r * w..(r + 1) * w];
            let q: Vec<f32> = if k % 7 == 0 {
                row.to_vec()
            } else {
                row.iter().map(|v| v + noise * next()).collect()
            };
            let none = |_: usize| false;
            let two = |c: usize| c == 0 || c == 4;
            for exclude in [&none as &(dyn Fn(usize) -> bool + Sync), &two] {
                let got = lib
                    .nearest("k", &q, exclude)
                    .map(|m| (m.clip as u32, m.frame as u32));
                assert_eq!(got, full(&q, exclude), "query {k}");
                // The three nearest of three different clips, as a full scan ranks them.
                let mut per_clip: Vec<(f32, usize)> = Vec::new();
                for r in (0..kind.rows.len()).filter(|&r| !exclude(kind.rows[r].0 as usize)) {
                    let row = &kind.features[r * w..(r + 1) * w];
                    let d = distance2_within(row, &q, f32::INFINITY).unwrap();
                    match per_clip
                        .iter_mut()
                        .find(|(_, br)| kind.rows[*br].0 == kind.rows[r].0)
                    {
                        Some(e) if d < e.0 => *e = (d, r),
                        Some(_) => {}
                        None => per_clip.push((d, r)),
                    }
                }
                per_clip.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                per_clip.truncate(3);
                assert_eq!(kind.nearest_k(&q, 3, exclude), per_clip, "query {k}, three");
                ties += usize::from(k % 7 == 0 && got.is_some_and(|(c, _)| c == 0));
                far += usize::from(k % 3 == 0);
            }
        }
        assert!(ties > 0 && far > 0);
        assert_eq!(lib.nearest("other", &vec![0.0; w], &|_| false), None);
    }
}
