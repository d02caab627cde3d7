//! Subset localization and retrieval (the paper's section VI, eq. 8).
//!
//! Similarity of a query (predicted momenta) and a candidate event (database momenta from its
//! push frame), both [`SAMPLES_PER_MATCH`] samples every 1/6 s, heading frame:
//! S = (1/10) Σᵢ Σⱼ wⱼ L̂ᵢⱼ · L̂'ᵢⱼ, with L̂ the normalized per-joint momenta and wⱼ a Gaussian of
//! joint depth (root heaviest), normalized over the joints that carry mass. A joint whose
//! momentum is ~0 in both counts as agreeing (1), in one only as 0.

use std::borrow::Cow;

use rayon::prelude::*;

use super::index::{LANES, Subset, Subsets, lanes_of, of_topology};
use crate::labels::{Direction, MotionType, SubsetKey};
use crate::physics::momentum::{SAMPLES_PER_MATCH, Samples};

/// Subsets larger than this are scanned in parallel.
pub const PARALLEL_SCAN_MIN: usize = 2048;

/// Joint weights: exp(−d²/(2σ²)) of hierarchy depth d, zero for massless joints, summing to 1.
pub fn joint_weights(depths: &[u32], massive: &[bool], sigma: f32) -> Vec<f32> {
    let w: Vec<f32> = depths
        .iter()
        .zip(massive)
        .map(|(&d, &m)| {
            if m {
                (-(d as f32).powi(2) / (2.0 * sigma * sigma)).exp()
            } else {
                0.0
            }
        })
        .collect();
    let sum: f32 = w.iter().sum();
    if sum > 0.0 {
        w.into_iter().map(|x| x / sum).collect()
    } else {
        w
    }
}

/// A query prepared for scanning: per sample and weighted joint, the joint's weight times the
/// lanes of its momentum ([`super::index::lanes_of`]), so that eq. 8 with an event is one dot
/// product with the event's lanes: w·(L̂ · L̂') where both move (a still momentum's direction is
/// zero, so one still and one moving give 0), plus w·1·1 where both are still. Joints of weight
/// 0 (massless) add nothing and are left out, as subsets leave them out
/// ([`Subset::packed`]).
pub struct Query {
    pub joints: usize,
    /// The joints of nonzero weight, ascending.
    packed: Vec<usize>,
    lanes: Vec<f32>,
}

impl Query {
    /// Prepares predicted momenta and joint weights.
    pub fn new(momenta: &Samples, weights: Vec<f32>) -> Self {
        let joints = momenta.joints;
        let packed: Vec<usize> = (0..joints)
            .filter(|&j| weights.get(j).is_some_and(|&w| w != 0.0))
            .collect();
        let mut lanes = Vec::with_capacity(SAMPLES_PER_MATCH * packed.len() * LANES);
        for i in 0..SAMPLES_PER_MATCH {
            for &j in &packed {
                let v = momenta
                    .values
                    .get(i * joints + j)
                    .copied()
                    .unwrap_or_default();
                lanes.extend(lanes_of(v).map(|x| weights[j] * x));
            }
        }
        Self {
            joints,
            packed,
            lanes,
        }
    }

    /// The query's lanes laid out as `subset`'s: its own when both hold the same joints (the
    /// session's body and its kind's agree on which joints carry mass), else rearranged onto
    /// the subset's joints (zero for those the query weighs 0; a weighted joint the subset does
    /// not hold, which a body of the kind never has, is dropped).
    pub fn lanes_for(&self, subset: &Subset) -> Cow<'_, [f32]> {
        if self.packed == subset.packed {
            return Cow::Borrowed(&self.lanes);
        }
        let mut out = Vec::with_capacity(subset.stride() * LANES);
        let n = self.packed.len();
        for i in 0..SAMPLES_PER_MATCH {
            for j in &subset.packed {
                match self.packed.binary_search(j) {
                    Ok(p) => {
                        let k = (i * n + p) * LANES;
                        out.extend_from_slice(&self.lanes[k..k + LANES]);
                    }
                    Err(_) => out.extend([0.0; LANES]),
                }
            }
        }
        Cow::Owned(out)
    }

    /// Similarity with event `e` (position within the subset).
    pub fn score(&self, s: &Subset, e: usize) -> f32 {
        score_lanes(&self.lanes_for(s), s, e)
    }
}

/// S of eq. 8 of event `e` of `s`, from the query's lanes laid out as `s`'s.
fn score_lanes(lanes: &[f32], s: &Subset, e: usize) -> f32 {
    dot(lanes, s.event_lanes(e)) / SAMPLES_PER_MATCH as f32
}

/// Σ aᵢbᵢ over the shorter slice, in eight independent partial sums so the compiler can use
/// vector registers (the lane counts are multiples of 8: 4 lanes × an even number of samples).
fn dot(a: &[f32], b: &[f32]) -> f32 {
    const W: usize = 8;
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f32; W];
    let (ac, bc) = (a.chunks_exact(W), b.chunks_exact(W));
    let tail: f32 = ac
        .remainder()
        .iter()
        .zip(bc.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ac.zip(bc) {
        for l in 0..W {
            acc[l] += x[l] * y[l];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// One scored candidate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidate {
    /// Position in [`crate::engine::Index::events`].
    pub event: usize,
    /// The similarity S of eq. 8, in [−1, 1] (higher is closer).
    pub score: f32,
    /// Extra costs beyond eq. 8 (the pose and balance terms, the neighbour-subset cost), ≥ 0; 0
    /// for the paper's retrieval. Candidates rank by [`Candidate::rank`].
    pub cost: f32,
}

impl Candidate {
    /// What candidates are ranked by: S − cost (higher is better).
    pub fn rank(&self) -> f32 {
        self.score - self.cost
    }
}

/// Scores every event of a subset (skipping those `exclude` rejects) by eq. 8 alone and returns
/// the best `top` by score, ties broken by the lower event position (deterministic).
pub fn scan(
    query: &Query,
    subset: &Subset,
    top: usize,
    exclude: &(dyn Fn(usize) -> bool + Sync),
) -> Vec<Candidate> {
    scan_with(query, subset, top, exclude, &|_| 0.0)
}

/// [`scan`] with an extra cost per event (`cost` takes the event's position in
/// [`crate::engine::Index::events`]; the pose term and the neighbour-subset cost of
/// [`crate::engine::RetrievalConfig`]), kept apart from the eq. 8 score and subtracted from it
/// only for ranking.
pub fn scan_with(
    query: &Query,
    subset: &Subset,
    top: usize,
    exclude: &(dyn Fn(usize) -> bool + Sync),
    cost: &(dyn Fn(usize) -> f32 + Sync),
) -> Vec<Candidate> {
    scan_above(query, subset, top, exclude, cost, f32::NEG_INFINITY)
}

/// The most S of eq. 8 can be, with room for rounding: a mean of weighted dot products of unit
/// vectors (and 1s), the weights summing to 1.
const SCORE_BOUND: f32 = 1.001;

/// Events scored between two updates of the pruning bar: one at a time would update it most
/// often, but each update selects the best `top` again.
const SCAN_CHUNK: usize = 32;
/// The same in parallel, for subsets of [`PARALLEL_SCAN_MIN`] events or more.
const PARALLEL_SCAN_CHUNK: usize = 512;

/// [`scan_with`], pruned: events are scored in order of their cost, and scoring stops once no
/// event left can rank (`SCORE_BOUND` − cost) at or above both `floor` and the `top`-th best
/// rank found so far. The result is what [`scan_with`] returns, except that candidates ranked
/// below `floor` may be missing (pass the `top`-th rank of other subsets searched with this one:
/// the best `top` of the union are unchanged). Costs are cheap next to eq. 8 (the pose term is
/// a 33-float distance), so with the pose term on most of a large subset is never scored.
pub fn scan_above(
    query: &Query,
    subset: &Subset,
    top: usize,
    exclude: &(dyn Fn(usize) -> bool + Sync),
    cost: &(dyn Fn(usize) -> f32 + Sync),
    floor: f32,
) -> Vec<Candidate> {
    // (cost, position in the subset) of every event not excluded, cheapest first; ties in
    // position order so the scoring order is deterministic.
    let mut order: Vec<(f32, usize)> = (0..subset.events.len())
        .filter(|&i| !exclude(subset.events[i]))
        .map(|i| (cost(subset.events[i]), i))
        .collect();
    order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let parallel = order.len() >= PARALLEL_SCAN_MIN;
    let lanes = query.lanes_for(subset);
    let score = |&(c, i): &(f32, usize)| Candidate {
        event: subset.events[i],
        score: score_lanes(&lanes, subset, i),
        cost: c,
    };
    let mut kept: Vec<Candidate> = Vec::new();
    let mut bar = floor;
    for chunk in order.chunks(if parallel {
        PARALLEL_SCAN_CHUNK
    } else {
        SCAN_CHUNK
    }) {
        // The first event that cannot reach the bar ends the scan: every one after it costs
        // as much or more. Its rank is below the bar strictly, so ties are all scored.
        let n = chunk.partition_point(|&(c, _)| SCORE_BOUND - c >= bar);
        if parallel {
            kept.par_extend(chunk[..n].par_iter().map(score));
        } else {
            kept.extend(chunk[..n].iter().map(score));
        }
        kept = best_of(kept, top);
        if top > 0 && kept.len() >= top {
            bar = bar.max(kept[top - 1].rank());
        }
        if n < chunk.len() {
            break;
        }
    }
    kept
}

/// The best `top` candidates by [`Candidate::rank`], ties broken by the lower event position.
pub fn best_of(mut all: Vec<Candidate>, top: usize) -> Vec<Candidate> {
    let cmp =
        |a: &Candidate, b: &Candidate| b.rank().total_cmp(&a.rank()).then(a.event.cmp(&b.event));
    if all.len() > top {
        all.select_nth_unstable_by(top, cmp);
        all.truncate(top);
    }
    all.sort_by(cmp);
    all
}

/// The subsets next to `key` that retrieval also searches when
/// [`crate::engine::RetrievalConfig::neighbour_cost`] is set: same topology, motion type, exertion joint and direction, strength one level off.
pub fn neighbours<'a>(
    subsets: &'a Subsets,
    topology: &'a str,
    key: SubsetKey,
) -> impl Iterator<Item = (SubsetKey, &'a Subset)> + 'a {
    of_topology(subsets, topology)
        .filter(move |(k, s)| {
            !s.events.is_empty()
                && k.motion == key.motion
                && k.exertion == key.exertion
                && k.direction == key.direction
                && (k.strength.index() as i32 - key.strength.index() as i32).abs() == 1
        })
        .map(|(k, s)| (*k, s))
}

/// How far apart two subset keys are, for falling back to the nearest non-empty subset:
/// motion type 8, exertion 4, each strength level 1, direction 2 (opposite 3).
pub fn key_distance(a: &SubsetKey, b: &SubsetKey) -> u32 {
    let motion = if a.motion == b.motion { 0 } else { 8 };
    let exertion = if a.exertion == b.exertion { 0 } else { 4 };
    let strength = (a.strength.index() as i32 - b.strength.index() as i32).unsigned_abs();
    let opposite = |x: Direction, y: Direction| {
        matches!(
            (x, y),
            (Direction::Front, Direction::Back)
                | (Direction::Back, Direction::Front)
                | (Direction::Left, Direction::Right)
                | (Direction::Right, Direction::Left)
        )
    };
    let direction = if a.direction == b.direction {
        0
    } else if opposite(a.direction, b.direction) {
        3
    } else {
        2
    };
    motion + exertion + strength + direction
}

/// The subset to search: the requested one if it has events, else the nearest non-empty one of
/// the same topology (ties: the lower key). `None` when the topology has no events at all.
/// `subsets` is [`crate::engine::Index::subsets`], or [`crate::engine::Index::subsets_for`] to
/// search every kind.
pub fn locate<'a>(
    subsets: &'a Subsets,
    topology: &'a str,
    want: SubsetKey,
) -> Option<(SubsetKey, &'a Subset)> {
    locate_with(subsets, topology, want, &|_| false)
}

/// [`locate`] where only events that `exclude` does not name count: a subset whose every event
/// is excluded is empty (the evaluation leaves a query's own base capture out).
pub fn locate_with<'a>(
    subsets: &'a Subsets,
    topology: &'a str,
    want: SubsetKey,
    exclude: &(dyn Fn(usize) -> bool + Sync),
) -> Option<(SubsetKey, &'a Subset)> {
    let has_some = |s: &Subset| s.events.iter().any(|&e| !exclude(e));
    if let Some(s) = subsets
        .get(&(topology.to_string(), want))
        .filter(|s| has_some(s))
    {
        return Some((want, s));
    }
    of_topology(subsets, topology)
        .filter(|(_, s)| has_some(s))
        .min_by_key(|(k, _)| (key_distance(&want, k), **k))
        .map(|(k, s)| (*k, s))
}

/// Every subset of a topology merged, for the whole-database baseline.
pub fn whole_database(subsets: &Subsets, topology: &str, motion: Option<MotionType>) -> Subset {
    let mut out = Subset::default();
    for (k, s) in of_topology(subsets, topology) {
        if motion.is_some_and(|m| m != k.motion) {
            continue;
        }
        out.joints = s.joints;
        out.packed.clone_from(&s.packed);
        out.events.extend_from_slice(&s.events);
        out.lanes.extend_from_slice(&s.lanes);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::labels::{Exertion, Strength};

    fn key(m: MotionType, e: Exertion, s: Strength, d: Direction) -> SubsetKey {
        SubsetKey {
            motion: m,
            exertion: e,
            strength: s,
            direction: d,
        }
    }

    #[test]
    fn distance_prefers_same_motion_and_joint() {
        let want = key(
            MotionType::Walk,
            Exertion::Back,
            Strength::B,
            Direction::Front,
        );
        let near = key(
            MotionType::Walk,
            Exertion::Back,
            Strength::C,
            Direction::Front,
        );
        let far = key(
            MotionType::Run,
            Exertion::Back,
            Strength::B,
            Direction::Front,
        );
        assert!(key_distance(&want, &near) < key_distance(&want, &far));
        assert_eq!(key_distance(&want, &want), 0);
    }

    #[test]
    fn costs_rank_but_leave_the_eq8_score_alone() {
        use glam::Vec3;
        let n = SAMPLES_PER_MATCH;
        let momenta = Samples {
            interval: 1.0 / 6.0,
            start: 0.0,
            joints: 1,
            values: vec![Vec3::X; n],
        };
        let q = Query::new(&momenta, vec![1.0]);
        // Event 0 agrees everywhere (S = 1), event 1 is opposite (S = −1).
        let mut s = Subset::new(1, vec![0]);
        for (e, d) in [Vec3::X, Vec3::NEG_X].into_iter().enumerate() {
            s.push_event(e, |_, _| d);
        }
        let top = scan_with(&q, &s, 2, &|_| false, &|e| if e == 0 { 2.5 } else { 0.0 });
        // Ranked by S − cost: −1 − 0 beats 1 − 2.5, but each keeps its own S and cost.
        assert_eq!(top[0].event, 1);
        assert!((top[0].score + 1.0).abs() < 1e-6 && top[0].cost == 0.0);
        assert!((top[1].score - 1.0).abs() < 1e-6 && top[1].cost == 2.5);
        assert!(top.iter().all(|c| (-1.0..=1.0 + 1e-6).contains(&c.score)));
    }

    #[test]
    fn eq8_is_the_same_whichever_joints_the_query_and_the_subset_hold() {
        use glam::Vec3;
        let n = SAMPLES_PER_MATCH;
        // Three joints: 0 and 2 carry mass in the subset's kind, 1 does not (its momenta are 0).
        let m = |i: usize, j: usize| match j {
            0 => Vec3::new(1.0, 0.2 * i as f32, 0.0),
            1 => Vec3::ZERO,
            _ => Vec3::new(0.0, 1.0, -0.1 * i as f32),
        };
        let mut s = Subset::new(3, vec![0, 2]);
        s.push_event(0, m);
        let query = |momenta: &dyn Fn(usize, usize) -> Vec3| Samples {
            interval: 1.0 / 6.0,
            start: 0.0,
            joints: 3,
            values: (0..n * 3).map(|k| momenta(k / 3, k % 3)).collect(),
        };
        // eq. 8 written out: unit directions, 1 where both are still, 0 where one is.
        let direct = |q: &Samples, w: &[f32]| {
            let mut total = 0.0;
            for i in 0..n {
                for j in [0, 2] {
                    let (a, b) = (q.values[i * 3 + j], m(i, j));
                    total += w[j]
                        * match (a.length() > 1e-4, b.length() > 1e-4) {
                            (true, true) => a.normalize().dot(b.normalize()),
                            (false, false) => 1.0,
                            _ => 0.0,
                        };
                }
            }
            total / n as f32
        };
        let q = query(&|i, j| m(i, j) + Vec3::new(0.3, -0.2 * j as f32, 0.1 * i as f32));
        // The subset's own joints weighted (the fast layout), one of them not weighted (laid
        // out onto the subset's), and a still joint in the query.
        for w in [[0.6, 0.0, 0.4], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]] {
            let got = Query::new(&q, w.to_vec()).score(&s, 0);
            assert!((got - direct(&q, &w)).abs() < 1e-6, "{w:?}: {got}");
        }
        let still = query(&|i, j| if j == 2 { Vec3::ZERO } else { m(i, j) });
        let got = Query::new(&still, vec![0.5, 0.0, 0.5]).score(&s, 0);
        assert!((got - direct(&still, &[0.5, 0.0, 0.5])).abs() < 1e-6);
        assert!(
            (got - 0.5).abs() < 1e-6,
            "joint 0 agrees (0.5), joint 2 still in one only (0)"
        );
        // A weighted joint the subset does not hold adds nothing.
        let got = Query::new(&q, vec![0.5, 0.2, 0.3]).score(&s, 0);
        assert!((got - direct(&q, &[0.5, 0.0, 0.3])).abs() < 1e-6);
    }

    #[test]
    fn the_pruned_scan_finds_what_scoring_every_event_finds() {
        use glam::Vec3;
        let n = SAMPLES_PER_MATCH;
        let mut seed = 7u32;
        let mut r = move || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) as f32 / (1u32 << 24) as f32 * 2.0 - 1.0
        };
        let joints = 4;
        let mut s = Subset::new(joints, (0..joints).collect());
        let events = 3000; // past PARALLEL_SCAN_MIN too
        for e in 0..events {
            let m: Vec<Vec3> = (0..n * joints)
                .map(|_| Vec3::new(r(), r(), r()) * if r() > -0.8 { 1.0 } else { 0.0 })
                .collect();
            s.push_event(e, |i, j| m[i * joints + j]);
        }
        let costs: Vec<f32> = (0..events).map(|_| (r() + 1.0) * 0.6).collect();
        let q = Query::new(
            &Samples {
                interval: 1.0 / 6.0,
                start: 0.0,
                joints,
                values: (0..n * joints).map(|_| Vec3::new(r(), r(), r())).collect(),
            },
            vec![0.4, 0.3, 0.2, 0.1],
        );
        for (top, cut) in [(1, 0), (5, 0), (5, 40), (50, 0)] {
            let exclude = |e: usize| e % 97 == cut;
            let every: Vec<Candidate> = (0..events)
                .filter(|&e| !exclude(e))
                .map(|e| Candidate {
                    event: e,
                    score: q.score(&s, e),
                    cost: costs[e],
                })
                .collect();
            let want = best_of(every, top);
            let got = scan_with(&q, &s, top, &exclude, &|e| costs[e]);
            assert_eq!(got, want, "top {top}");
            // With a floor at the 3rd best rank, the best 3 are still there.
            let floor = want[2.min(want.len() - 1)].rank();
            let above = scan_above(&q, &s, top, &exclude, &|e| costs[e], floor);
            assert_eq!(above[..3.min(top)], want[..3.min(top)]);
        }
    }

    #[test]
    fn weights_are_gaussian_and_skip_massless() {
        let w = joint_weights(&[0, 1, 2, 3], &[true, true, true, false], 1.5);
        assert!(w[0] > w[1] && w[1] > w[2]);
        assert_eq!(w[3], 0.0);
        assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-6);
    }
}
