//! Joint roles from the skeleton's structure, with names as hints.
//!
//! A client's character rarely uses one of the namings recoil knows, so roles are solved from
//! the rest pose (Y up, any unit) and the hierarchy alone; the name rules of [`super::names`]
//! only add confidence, break the left/right tie when the feet give no facing, and tell eyes
//! from other helpers. The solver:
//! 1. **Feet and head.** Every leaf of the hierarchy has a tip (its End Site, else the joint).
//!    The lowest tip is one foot; the other foot is the lowest tip whose common ancestor with
//!    the first sits at least half-way up to the hips (two toes of one foot part at the ankle).
//!    The head tip is the highest tip near the vertical axis through the root (hands of a
//!    T-pose reach far sideways).
//! 2. **Pelvis** is the common ancestor of both feet and the head tip; joints above it
//!    (placeholder roots) are extras.
//! 3. **Limb chains.** A leg is the path from the pelvis to a foot tip; an arm is one of the two
//!    branches off the spine path (pelvis → head tip) that reach farthest. Along a chain, the
//!    extremity joint (ankle, wrist) is the first whose subtree reaches less than
//!    [`EXTREMITY_RATIO`] of the distance already covered; the middle joint (knee, elbow) and
//!    the proximal one (hip, shoulder) are the nearest joints before it that are at least
//!    [`MIN_SEGMENT`] of the limb's reach away. What comes before is a hip joint or clavicle,
//!    what comes after the extremity is toe or finger; side branches are extras (twist bones).
//! 4. **Spine, neck, head** along the spine path: up to the joint the arms leave from is spine
//!    (its lower part [`LOWER_SPINE_SHARE`] lower spine), then neck, then the head joint (the
//!    first whose remaining reach is under [`HEAD_RATIO`] of the distance from the arm branch).
//! 5. **Sides** from geometry: forward is where the feet point (ankle → toe tip), left is
//!    up × forward, a limb's side is the sign of its lateral position. If every named limb says
//!    the opposite, the names win (a rig whose feet point backwards).

use glam::Vec3;
use serde::Serialize;

use super::names::{self, Role, Side};
use super::skeleton::Skeleton;

/// A chain's extremity (ankle, wrist) is the first joint whose subtree reaches less than this
/// share of the distance along the chain from its start to it (a hand with fingers reaches
/// ~0.3 of the arm, a forearm ~1).
pub const EXTREMITY_RATIO: f32 = 0.45;
/// A limb segment (thigh, shin, upper arm, forearm) spans at least this share of the chain's
/// reach; shorter bones are helpers or zero-length joints.
pub const MIN_SEGMENT: f32 = 0.2;
/// The head joint is the first joint after the arm branch whose subtree reaches less than this
/// share of its distance from the branch.
pub const HEAD_RATIO: f32 = 0.65;
/// Share of the spine joints (pelvis to arm branch) that are lower spine (at least one).
pub const LOWER_SPINE_SHARE: f32 = 0.4;
/// Two tips are different feet when their common ancestor is at least this share of the way
/// from the lowest tip up to the body's middle.
pub const FOOT_SPLIT: f32 = 0.5;

/// The solved roles of a skeleton.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RoleMap {
    /// Role and side per joint.
    pub roles: Vec<(Role, Side)>,
    /// Index of the pelvis (the root unless the root is a placeholder above it).
    pub pelvis: usize,
    /// Per joint: 1 when structure and name agree, 0.75 when the name says nothing, 0.5 when
    /// they disagree (structure wins).
    pub confidence: Vec<f32>,
    /// Rest-pose facing (unit, horizontal), from the feet.
    pub forward: Vec3,
    /// Things a user should know (missing limbs, names overruled).
    pub warnings: Vec<String>,
    /// True when the structure gave the roles; false when it showed no body and the names
    /// were all there was.
    pub from_structure: bool,
}

impl RoleMap {
    /// Mean confidence over all joints.
    pub fn overall_confidence(&self) -> f32 {
        let n = self.confidence.len().max(1) as f32;
        self.confidence.iter().sum::<f32>() / n
    }

    /// The first joint with this role and side.
    pub fn find(&self, role: Role, side: Side) -> Option<usize> {
        self.roles.iter().position(|&r| r == (role, side))
    }

    /// Share of the core roles (pelvis, spine, head, both thighs, shins, feet, upper arms,
    /// forearms, hands) that were found.
    pub fn core_coverage(&self) -> f32 {
        let mut want: Vec<(Role, Side)> = vec![
            (Role::Pelvis, Side::Center),
            (Role::LowerSpine, Side::Center),
            (Role::UpperSpine, Side::Center),
            (Role::Head, Side::Center),
        ];
        for s in [Side::Left, Side::Right] {
            for r in [
                Role::Thigh,
                Role::Shin,
                Role::Foot,
                Role::UpperArm,
                Role::Forearm,
                Role::Hand,
            ] {
                want.push((r, s));
            }
        }
        let found = want.iter().filter(|w| self.roles.contains(w)).count();
        found as f32 / want.len() as f32
    }
}

/// Rest-pose position of every joint (offsets accumulated, no rotation), in file units.
pub fn rest_positions(skel: &Skeleton) -> Vec<Vec3> {
    let mut pos = vec![Vec3::ZERO; skel.len()];
    for j in 1..skel.len() {
        if let Some(p) = skel.parents[j] {
            pos[j] = pos[p] + skel.offsets[j];
        }
    }
    pos
}

/// Global positions and orientations of the skeleton's reference pose: the standing pose of
/// [`Skeleton::reference`] when it has one, else the rest pose (offsets, identity rotations).
/// Root at the origin.
pub fn reference_pose(skel: &Skeleton) -> (Vec<Vec3>, Vec<glam::Quat>) {
    let n = skel.len();
    let local = skel
        .reference
        .as_ref()
        .filter(|r| r.len() == n)
        .cloned()
        .unwrap_or_else(|| vec![glam::Quat::IDENTITY; n]);
    super::kinematics::global_pose(skel, Vec3::ZERO, &local)
}

/// Gives a clip's skeleton a standing reference pose when its rest pose does not show a body
/// (see [`Skeleton::reference`]): the first frame whose roles cover more than the rest
/// pose's, among a few spread over the clip. The clip must be Y-up. Returns whether it did.
pub fn ensure_reference(clip: &mut super::Clip) -> bool {
    let quality = |m: RoleMap| {
        if m.from_structure {
            m.core_coverage()
        } else {
            0.0
        }
    };
    let rest = quality(solve(&clip.skeleton));
    if rest >= 1.0 || clip.frames() == 0 {
        return false;
    }
    let mut best = (rest, None);
    for k in 0..5 {
        let f = k * (clip.frames() - 1) / 4;
        let mut s = (*clip.skeleton).clone();
        s.reference = Some(clip.frame_rotations(f).to_vec());
        let c = quality(solve(&s));
        if c > best.0 + 1e-6 {
            best = (c, Some(f));
        }
        if c >= 1.0 {
            break;
        }
    }
    let Some(f) = best.1 else { return false };
    let r = clip.frame_rotations(f).to_vec();
    std::sync::Arc::make_mut(&mut clip.skeleton).reference = Some(r);
    true
}

/// Leg length of a skeleton (its units): hip to knee plus knee to ankle in the rest pose (the
/// thigh, shin and foot joints of the solved roles), the mean of both legs; `None` when no leg
/// is found.
pub fn leg_length(skel: &Skeleton) -> Option<f32> {
    solve(skel).leg_length(skel)
}

impl RoleMap {
    /// [`leg_length`] with these roles (solved from `skel`), for callers that have them.
    pub fn leg_length(&self, skel: &Skeleton) -> Option<f32> {
        leg_length_of(self, skel)
    }
}

fn leg_length_of(map: &RoleMap, skel: &Skeleton) -> Option<f32> {
    let pos = reference_pose(skel).0;
    let side = |s: Side| {
        let thigh = map.find(Role::Thigh, s)?;
        let shin = map.find(Role::Shin, s)?;
        let foot = map.find(Role::Foot, s)?;
        Some((pos[shin] - pos[thigh]).length() + (pos[foot] - pos[shin]).length())
    };
    match (side(Side::Left), side(Side::Right)) {
        (Some(a), Some(b)) => Some(0.5 * (a + b)),
        (a, b) => a.or(b),
    }
    .filter(|l| *l > 0.0)
}

/// Rest-pose geometry shared by the solver's steps.
struct Rest<'a> {
    skel: &'a Skeleton,
    children: Vec<Vec<usize>>,
    pos: Vec<Vec3>,
    /// Tip of each joint: its End Site (the farthest one), else the joint itself.
    tip: Vec<Vec3>,
    /// Farthest tip distance from each joint over its subtree.
    reach: Vec<f32>,
}

impl<'a> Rest<'a> {
    fn new(skel: &'a Skeleton) -> Self {
        let n = skel.len();
        let children = skel.children();
        let (pos, rot) = reference_pose(skel);
        let mut tip = pos.clone();
        for &(j, o) in &skel.end_sites {
            let end = pos[j] + rot[j] * o;
            if (end - pos[j]).length() > (tip[j] - pos[j]).length() {
                tip[j] = end;
            }
        }
        let mut r = Rest {
            skel,
            children,
            pos,
            tip,
            reach: vec![0.0; n],
        };
        for j in 0..n {
            r.reach[j] = r
                .subtree(j)
                .iter()
                .map(|&k| (r.tip[k] - r.pos[j]).length())
                .fold(0.0, f32::max);
        }
        r
    }

    /// Joints of the subtree of `j`, `j` first.
    fn subtree(&self, j: usize) -> Vec<usize> {
        let mut out = vec![j];
        let mut i = 0;
        while i < out.len() {
            out.extend(self.children[out[i]].iter().copied());
            i += 1;
        }
        out
    }

    fn leaves(&self) -> Vec<usize> {
        (0..self.skel.len())
            .filter(|&j| self.children[j].is_empty())
            .collect()
    }

    /// Path from the root to `j`, root first.
    fn path(&self, j: usize) -> Vec<usize> {
        let mut p = vec![j];
        while let Some(q) = self.skel.parents[*p.last().expect("non-empty")] {
            p.push(q);
        }
        p.reverse();
        p
    }

    fn lca(&self, a: usize, b: usize) -> usize {
        let (pa, pb) = (self.path(a), self.path(b));
        let mut last = 0;
        for (x, y) in pa.iter().zip(&pb) {
            if x != y {
                break;
            }
            last = *x;
        }
        last
    }
}

/// Solves the roles of a skeleton (see the module documentation). Never fails: a skeleton with
/// no legs or arms gets what can be found, extras for the rest and a warning.
pub fn solve(skel: &Skeleton) -> RoleMap {
    let n = skel.len();
    let hints: Vec<(Role, Side)> = skel.names.iter().map(|s| names::classify(s)).collect();
    let mut roles = vec![(Role::Extra, Side::Center); n];
    let mut warnings = Vec::new();
    if n < 2 {
        roles
            .iter_mut()
            .for_each(|r| *r = (Role::Pelvis, Side::Center));
        return finish(skel, roles, hints, 0, Vec3::Z, warnings);
    }
    let rest = Rest::new(skel);
    let Some((foot_a, foot_b, head_tip)) = extremities(&rest) else {
        // No body in the structure (a fragment, a single limb): the names are all there is.
        warnings.push("no two legs and a head found in the rest pose; roles from the names".into());
        for (j, h) in hints.iter().enumerate() {
            roles[j] = match h.0 {
                Role::Unknown => (Role::Extra, Side::Center),
                _ => *h,
            };
        }
        roles[0] = (Role::Pelvis, Side::Center);
        let mut m = finish(skel, roles, hints, 0, Vec3::Z, warnings);
        m.from_structure = false;
        return m;
    };
    let pelvis = rest.lca(rest.lca(foot_a, foot_b), head_tip);
    roles[pelvis] = (Role::Pelvis, Side::Center);
    let mut limbs: Vec<(Vec<usize>, bool)> = Vec::new(); // (chain, is_leg)
    for foot in [foot_a, foot_b] {
        let chain = chain_below(&rest, pelvis, foot);
        limbs.push((chain, true));
    }
    let spine = chain_below(&rest, pelvis, head_tip);
    let arms = arm_branches(&rest, &spine, pelvis);
    if arms.len() < 2 {
        warnings.push(format!("{} arm(s) found, 2 expected", arms.len()));
    }
    let branch = arms.iter().map(|a| a.0).max();
    for &(_, start) in &arms {
        let chain = main_chain(&rest, start);
        limbs.push((chain, false));
    }
    label_spine(&rest, &spine, branch, &mut roles);
    for (chain, is_leg) in &limbs {
        label_limb(&rest, chain, *is_leg, &mut roles);
    }
    label_extremities(&rest, &mut roles);
    let forward = facing(&rest, &roles);
    assign_sides(&rest, &mut roles, &hints, forward, pelvis, &mut warnings);
    finish(skel, roles, hints, pelvis, forward, warnings)
}

/// Lowest tip, the other foot's tip and the head tip (joint indices of leaves).
fn extremities(rest: &Rest) -> Option<(usize, usize, usize)> {
    let leaves = rest.leaves();
    let y = |j: usize| rest.tip[j].y;
    let foot_a = *leaves.iter().min_by(|&&a, &&b| y(a).total_cmp(&y(b)))?;
    let top = leaves.iter().map(|&j| y(j)).fold(f32::MIN, f32::max);
    let height = top - y(foot_a);
    if height <= 0.0 {
        return None;
    }
    let root = rest.pos[0];
    let horizontal = |j: usize| {
        let d = rest.tip[j] - root;
        Vec3::new(d.x, 0.0, d.z).length()
    };
    let head_tip = *leaves
        .iter()
        .filter(|&&j| horizontal(j) < 0.35 * height)
        .max_by(|&&a, &&b| y(a).total_cmp(&y(b)))?;
    let middle = 0.5 * (y(foot_a) + y(head_tip));
    let split = y(foot_a) + FOOT_SPLIT * (middle - y(foot_a));
    let foot_b = *leaves
        .iter()
        .filter(|&&j| j != foot_a && j != head_tip)
        .filter(|&&j| {
            let l = rest.lca(foot_a, j);
            rest.pos[l].y >= split
        })
        .filter(|&&j| y(j) < middle)
        .min_by(|&&a, &&b| y(a).total_cmp(&y(b)))?;
    Some((foot_a, foot_b, head_tip))
}

/// Path from the child of `top` towards `leaf`, down to `leaf`.
fn chain_below(rest: &Rest, top: usize, leaf: usize) -> Vec<usize> {
    let path = rest.path(leaf);
    let i = path.iter().position(|&j| j == top).map_or(0, |i| i + 1);
    path[i..].to_vec()
}

/// Follows the child that reaches farthest from `start` down to a leaf.
fn main_chain(rest: &Rest, start: usize) -> Vec<usize> {
    let mut chain = vec![start];
    let mut j = start;
    while let Some(&next) = rest.children[j].iter().max_by(|&&a, &&b| {
        let ra = rest.reach[a] + (rest.pos[a] - rest.pos[j]).length();
        let rb = rest.reach[b] + (rest.pos[b] - rest.pos[j]).length();
        ra.total_cmp(&rb)
    }) {
        chain.push(next);
        j = next;
    }
    chain
}

/// The two branches off the spine path (above the pelvis) that reach farthest: (index on the
/// spine path of the joint they leave from, first joint of the branch).
fn arm_branches(rest: &Rest, spine: &[usize], pelvis: usize) -> Vec<(usize, usize)> {
    let mut cands: Vec<(usize, usize, f32)> = Vec::new();
    for (i, &s) in spine.iter().enumerate() {
        for &c in &rest.children[s] {
            if spine.contains(&c) || c == pelvis {
                continue;
            }
            let reach = rest.reach[c] + (rest.pos[c] - rest.pos[s]).length();
            cands.push((i, c, reach));
        }
    }
    cands.sort_by(|a, b| b.2.total_cmp(&a.2));
    let spine_len = (rest.tip[*spine.last().unwrap_or(&pelvis)] - rest.pos[pelvis]).length();
    cands
        .into_iter()
        .filter(|c| c.2 > 0.5 * spine_len)
        .take(2)
        .map(|c| (c.0, c.1))
        .collect()
}

/// Spine, neck and head along the spine path; `branch` is the index of the arms' joint.
fn label_spine(rest: &Rest, spine: &[usize], branch: Option<usize>, roles: &mut [(Role, Side)]) {
    if spine.is_empty() {
        return;
    }
    // Without arms, the spine is the lower 60 % of the path.
    let b = branch
        .unwrap_or((spine.len() as f32 * 0.6) as usize)
        .min(spine.len() - 1);
    let lower = ((b + 1) as f32 * LOWER_SPINE_SHARE).floor().max(1.0) as usize;
    for (i, &j) in spine.iter().enumerate().take(b + 1) {
        let r = if i < lower && b > 0 {
            Role::LowerSpine
        } else {
            Role::UpperSpine
        };
        roles[j] = (r, Side::Center);
    }
    let from = rest.pos[spine[b]];
    let last = spine.len() - 1;
    // A top joint with no extent (a leaf with no End Site length) is the head itself: its
    // segment is unknown, the bone below it is the neck.
    let bare_top = last > b && rest.reach[spine[last]] <= 1e-4 * rest.reach[spine[0]].max(1e-9);
    let head = (b + 1..spine.len())
        .filter(|_| !bare_top)
        .find(|&i| {
            let j = spine[i];
            let d = (rest.pos[j] - from).length();
            d > 0.0 && rest.reach[j] < HEAD_RATIO * d
        })
        .unwrap_or(spine.len() - 1);
    for &j in &spine[b + 1..head.max(b + 1)] {
        roles[j] = (Role::Neck, Side::Center);
    }
    if head > b {
        roles[spine[head]] = (Role::Head, Side::Center);
    }
}

/// Labels one limb chain (leg or arm).
fn label_limb(rest: &Rest, chain: &[usize], is_leg: bool, roles: &mut [(Role, Side)]) {
    let (base, mid, top, before, after) = if is_leg {
        (
            Role::Foot,
            Role::Shin,
            Role::Thigh,
            Role::HipJoint,
            Role::Toe,
        )
    } else {
        (
            Role::Hand,
            Role::Forearm,
            Role::UpperArm,
            Role::Clavicle,
            Role::Finger,
        )
    };
    // Distances along the chain (its bones' lengths summed), not straight across: a bent knee
    // or elbow in the reference pose (a running frame, a crouch) brings the foot near the hip
    // but leaves every bone as long as it is.
    let along: Vec<f32> = std::iter::once(0.0)
        .chain(chain.windows(2).scan(0.0, |sum, w| {
            *sum += (rest.pos[w[1]] - rest.pos[w[0]]).length();
            Some(*sum)
        }))
        .collect();
    let last = chain.len() - 1;
    let reach = rest.reach[chain[0]]
        .max(along[last] + (rest.tip[chain[last]] - rest.pos[chain[last]]).length())
        .max(1e-9);
    let ext = (1..chain.len())
        .find(|&i| rest.reach[chain[i]] < EXTREMITY_RATIO * along[i])
        .unwrap_or(last);
    let far = |from: usize, i: usize| along[i] - along[from];
    let m = (0..ext).rev().find(|&i| far(i, ext) >= MIN_SEGMENT * reach);
    let t = m.and_then(|m| (0..m).rev().find(|&i| far(i, m) >= MIN_SEGMENT * reach));
    for (i, &j) in chain.iter().enumerate() {
        let role = match (m, t) {
            _ if i == ext => base,
            _ if i > ext => after,
            (Some(m), _) if i >= m => mid,
            (Some(_), Some(t)) if i >= t => top,
            (Some(_), Some(_)) => before,
            // Too few segments: what there is goes to the proximal bone.
            (Some(_), None) => top,
            (None, _) => top,
        };
        roles[j] = (role, Side::Center);
    }
    // Side branches: after the extremity they are toes/fingers, before it helpers (extras).
    for &j in &chain[ext..] {
        for k in rest.subtree(j).into_iter().skip(1) {
            if roles[k].0 == Role::Extra {
                roles[k] = (after, Side::Center);
            }
        }
    }
}

/// Leaves and helpers hanging off toes and fingers keep their parent's kind.
fn label_extremities(rest: &Rest, roles: &mut [(Role, Side)]) {
    for j in 1..roles.len() {
        if roles[j].0 != Role::Extra {
            continue;
        }
        if let Some(p) = rest.skel.parents[j]
            && matches!(roles[p].0, Role::Finger | Role::Toe)
        {
            roles[j] = roles[p];
        }
    }
}

/// Rest facing: mean horizontal direction from each foot joint to its chain's tip.
fn facing(rest: &Rest, roles: &[(Role, Side)]) -> Vec3 {
    let mut sum = Vec3::ZERO;
    for j in 0..roles.len() {
        if roles[j].0 != Role::Foot {
            continue;
        }
        let tip = rest
            .subtree(j)
            .into_iter()
            .map(|k| rest.tip[k])
            .max_by(|a, b| {
                let da = (*a - rest.pos[j]).length();
                let db = (*b - rest.pos[j]).length();
                da.total_cmp(&db)
            })
            .unwrap_or(rest.pos[j]);
        let d = tip - rest.pos[j];
        sum += Vec3::new(d.x, 0.0, d.z);
    }
    sum.try_normalize().unwrap_or(Vec3::ZERO)
}

/// Sides from the lateral position of each limb joint (see the module documentation).
fn assign_sides(
    rest: &Rest,
    roles: &mut [(Role, Side)],
    hints: &[(Role, Side)],
    forward: Vec3,
    pelvis: usize,
    warnings: &mut Vec<String>,
) {
    let mut left = Vec3::Y.cross(forward);
    let origin = rest.pos[pelvis];
    // Each limb's side from the mean lateral position of its joints' tips.
    let lateral = |j: usize, left: Vec3| (0.5 * (rest.pos[j] + rest.tip[j]) - origin).dot(left);
    let limb_roots: Vec<usize> = (0..roles.len())
        .filter(|&j| {
            is_sided(roles[j].0) && rest.skel.parents[j].is_some_and(|p| !is_sided(roles[p].0))
        })
        .collect();
    let limb_side = |root: usize, left: Vec3| {
        let sub = rest.subtree(root);
        let s: f32 = sub.iter().map(|&k| lateral(k, left)).sum();
        if s >= 0.0 { Side::Left } else { Side::Right }
    };
    if left.length() < 0.5 {
        // No facing from the feet: fall back on the names.
        warnings.push("the feet give no facing; sides from the names".into());
        left = Vec3::X;
    }
    let (mut agree, mut disagree) = (0, 0);
    for &r in &limb_roots {
        let side = limb_side(r, left);
        let named: Vec<Side> = rest
            .subtree(r)
            .iter()
            .map(|&k| hints[k].1)
            .filter(|s| *s != Side::Center)
            .collect();
        let votes_same = named.iter().filter(|&&s| s == side).count();
        let votes_other = named.len() - votes_same;
        if votes_same > votes_other {
            agree += 1;
        } else if votes_other > votes_same {
            disagree += 1;
        }
    }
    if disagree >= 2 && agree == 0 {
        warnings.push("every named limb contradicts the feet's facing; the names win".into());
        left = -left;
    }
    let mut sides: Vec<(usize, Side)> = limb_roots
        .iter()
        .map(|&r| (r, limb_side(r, left)))
        .collect();
    // Two limbs of one kind (legs, arms, eyes) are a left and a right, whatever the reference
    // pose does with them (an arm swung across the body in a walking frame, a foot crossed over):
    // the one whose root sits further left is the left one.
    for i in 0..sides.len() {
        let role = roles[sides[i].0].0;
        let pair: Vec<usize> = (0..sides.len())
            .filter(|&k| roles[sides[k].0].0 == role)
            .collect();
        if let [a, b] = pair[..]
            && a == i
        {
            let (la, lb) = (lateral(sides[a].0, left), lateral(sides[b].0, left));
            let a_left = la > lb || (la == lb && sides[a].1 == Side::Left);
            sides[a].1 = if a_left { Side::Left } else { Side::Right };
            sides[b].1 = if a_left { Side::Right } else { Side::Left };
        }
    }
    for (r, side) in sides {
        for k in rest.subtree(r) {
            if is_sided(roles[k].0) {
                roles[k].1 = side;
            }
        }
    }
    // Extras off the body's midline get a side too.
    for j in 0..roles.len() {
        if roles[j].0 == Role::Extra {
            let l = lateral(j, left);
            if l.abs() > 1e-6 * (1.0 + rest.reach[0]) {
                roles[j].1 = if l > 0.0 { Side::Left } else { Side::Right };
            }
        }
    }
}

fn is_sided(r: Role) -> bool {
    !matches!(
        r,
        Role::Pelvis
            | Role::LowerSpine
            | Role::UpperSpine
            | Role::Neck
            | Role::Head
            | Role::Extra
            | Role::Unknown
    )
}

/// Final touches: eyes named as such, confidences, placeholder roots above the pelvis.
fn finish(
    skel: &Skeleton,
    mut roles: Vec<(Role, Side)>,
    hints: Vec<(Role, Side)>,
    pelvis: usize,
    forward: Vec3,
    mut warnings: Vec<String>,
) -> RoleMap {
    for (j, r) in roles.iter_mut().enumerate() {
        if r.0 == Role::Extra && hints[j].0 == Role::Eye {
            *r = hints[j];
        }
    }
    let confidence: Vec<f32> = roles
        .iter()
        .zip(&hints)
        .map(|(r, h)| match h.0 {
            Role::Unknown => 0.75,
            _ if h == r => 1.0,
            // Spine joints split lower/upper by position; a name that says spine agrees.
            Role::LowerSpine | Role::UpperSpine
                if matches!(r.0, Role::LowerSpine | Role::UpperSpine) =>
            {
                1.0
            }
            _ => 0.5,
        })
        .collect();
    let overruled = confidence.iter().filter(|&&c| c < 0.6).count();
    if overruled > 0 {
        warnings.push(format!(
            "{overruled} joint name(s) say another role than the structure (structure kept)"
        ));
    }
    let _ = skel;
    RoleMap {
        roles,
        pelvis,
        confidence,
        forward,
        warnings,
        from_structure: true,
    }
}
