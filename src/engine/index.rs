//! The in-memory index: every perturbation event's momentum samples packed in flat arrays per
//! subset, ready for a scan; and the clips they come from, for blending.
//!
//! The store fills it ([`crate::store`] loads clips and events from SQLite); the engine only
//! reads it. [`IndexHandle`] swaps a freshly loaded index in atomically while readers go on
//! reading the old one.

use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, OnceLock};

use arc_swap::ArcSwap;
use glam::Vec3;

use crate::labels::{MotionType, SubsetKey};
use crate::mocap::retarget::Retarget;
use crate::mocap::{Clip, Skeleton};
use crate::physics::momentum::SAMPLES_PER_MATCH;

/// A clip of the database, in memory (metres, seconds).
#[derive(Clone, Debug)]
pub struct ClipRecord {
    /// Database id.
    pub id: i64,
    pub name: String,
    /// Topology id of the skeleton ([`Skeleton::topology_id`]).
    pub topology: String,
    pub motion: MotionType,
    pub clip: Arc<Clip>,
    /// Subject mass (kg) and height (m).
    pub mass: f32,
    pub height: f32,
}

/// A perturbation event of a clip.
#[derive(Clone, Debug)]
pub struct EventRecord {
    /// Database id.
    pub id: i64,
    /// Position of its clip in [`Index::clips`].
    pub clip: usize,
    /// Frame of the clip where the push lands.
    pub frame: usize,
    pub key: SubsetKey,
    /// Force (N) in the heading frame at the push, and its impulse (N·s).
    pub force_heading: Vec3,
    pub impulse: f32,
    /// True when the labels came from a manifest, false when detected.
    pub labelled: bool,
    /// Events with the same group come from one base capture and push time (simulated variants
    /// of one push); leave-one-out evaluation excludes the whole group of a query.
    pub group: String,
    /// What the push did to the body (simulated physical reactions), when known.
    pub outcome: Option<crate::labels::Outcome>,
    /// Per-joint angular momentum (heading frame, kg·m²/s): [`SAMPLES_PER_MATCH`] samples every
    /// 1/6 s from the push frame, `momenta[s * joints + j]`. Fewer samples when the clip ends.
    pub momenta: Vec<Vec3>,
}

/// The events of one subset, their momenta packed for a linear scan.
#[derive(Clone, Debug, Default)]
pub struct Subset {
    /// Positions in [`Index::events`].
    pub events: Vec<usize>,
    pub joints: usize,
    /// The joints whose momenta are held, ascending: those that carry mass in the kind's body
    /// ([`massive_joints`]). The others' momenta are zero and eq. 8 weighs them 0.
    pub packed: Vec<usize>,
    /// [`LANES`] floats per sample and packed joint, `SAMPLES_PER_MATCH × packed.len()` of them
    /// per event, in event order: the momentum's unit direction (zero where it is ~0 or the
    /// clip ended) and a 1 where it is ~0 ("still"), else 0. Laid out so that eq. 8 is one dot
    /// product with the query's weighted lanes ([`super::retrieve::Query`]).
    pub lanes: Vec<f32>,
}

/// The joints of a skeleton (metres) that carry mass in its default body, ascending: the ones
/// retrieval compares.
pub fn massive_joints(skeleton: &crate::mocap::Skeleton) -> Vec<usize> {
    crate::physics::body::BodyModel::default_for(skeleton)
        .massive_joints()
        .collect()
}

/// Floats per sample and joint in [`Subset::lanes`]: x, y, z of the direction, and "still".
pub const LANES: usize = 4;

/// The lanes of one momentum: its unit direction and 0, or zero and 1 when it is ~0.
pub fn lanes_of(v: Vec3) -> [f32; LANES] {
    let m = v.length();
    if m > MIN_MOMENTUM {
        let d = v / m;
        [d.x, d.y, d.z, 0.0]
    } else {
        [0.0, 0.0, 0.0, 1.0]
    }
}

impl Subset {
    /// An empty subset of a kind of `joints` joints that holds the momenta of `packed`.
    pub fn new(joints: usize, packed: Vec<usize>) -> Self {
        Self {
            joints,
            packed,
            ..Default::default()
        }
    }

    /// Samples × packed joints per event.
    pub fn stride(&self) -> usize {
        SAMPLES_PER_MATCH * self.packed.len()
    }

    /// The lanes of event `e` (position within the subset).
    pub fn event_lanes(&self, e: usize) -> &[f32] {
        let n = self.stride() * LANES;
        &self.lanes[e * n..(e + 1) * n]
    }

    /// Appends an event: `momentum(sample, joint)` for every sample and packed joint.
    pub fn push_event(&mut self, event: usize, momentum: impl Fn(usize, usize) -> Vec3) {
        self.events.push(event);
        for i in 0..SAMPLES_PER_MATCH {
            for &j in &self.packed {
                self.lanes.extend(lanes_of(momentum(i, j)));
            }
        }
    }

    /// Whether momentum `k` (sample-major over the packed joints) of event `e` is ~0 (below
    /// [`MIN_MOMENTUM`]).
    pub fn still(&self, e: usize, k: usize) -> bool {
        self.event_lanes(e)[k * LANES + 3] != 0.0
    }

    /// The unit direction of momentum `k` (as in [`Subset::still`]) of event `e` (zero when it
    /// is still).
    pub fn direction(&self, e: usize, k: usize) -> Vec3 {
        let l = &self.event_lanes(e)[k * LANES..k * LANES + 3];
        Vec3::new(l[0], l[1], l[2])
    }
}

/// Subsets keyed by (topology, subset key).
pub type Subsets = BTreeMap<(String, SubsetKey), Subset>;

/// Retrieval across skeleton kinds ([`Index::pooled`]): for every kind of the database, the
/// events of *every* kind, their momenta remapped role to role onto that kind's joints, and
/// the mappings that carry a retrieved clip over.
#[derive(Debug, Default)]
pub struct Pooled {
    /// Keyed by (the kind retrieved for, subset key); each subset holds the events of all kinds
    /// with that key, `joints` being the kind's.
    pub subsets: Subsets,
    /// Role-to-role mappings (source kind, target kind) → the source's poses as the target's,
    /// at the source's size ([`Retarget::at_source_size`]); for every pair of distinct kinds.
    pub retargets: HashMap<(String, String), Arc<Retarget>>,
}

/// Everything the engine retrieves from.
#[derive(Clone, Debug, Default)]
pub struct Index {
    pub clips: Vec<ClipRecord>,
    pub events: Vec<EventRecord>,
    /// Subsets keyed by (topology, subset key).
    pub subsets: Subsets,
    /// Skeletons by topology id (the first clip's bone lengths).
    pub skeletons: HashMap<String, Arc<Skeleton>>,
    /// Pose features ([`super::features::pose_features`]) of every event at its push frame,
    /// parallel to `events`.
    pub pose_features: Vec<Vec<f32>>,
    /// Where each event's push left its body's balance
    /// ([`super::features::balance_features`] of its pose features and its push's velocity
    /// change), parallel to `events`.
    pub balance: Vec<Option<[f32; super::features::BALANCE_FEATURES]>>,
    /// The unperturbed twin of every event, parallel to `events`: for a simulated push (group
    /// `"<base clip>@…"`), the base capture and its frame at the push, when the base is in the
    /// index (`find_twin`). The difference
    /// between an event's clip and its twin is the reaction alone ([`super::blend::layer`]).
    pub twins: Vec<Option<(usize, usize)>>,
    /// The rig ([`super::Rig`]) of every clip's skeleton, parallel to `clips` (clips sharing a
    /// skeleton share it).
    pub rigs: Vec<Arc<super::Rig>>,
    /// The feet's contacts, frame by frame, of every clip that is some event's twin
    /// (`continuation::contacts_of`), parallel to `clips`; empty for the other clips
    /// and where the roles solve no legs. What a layered reaction's legs are judged by: how
    /// well the retrieved take steps with the character.
    pub twin_contacts: Vec<Vec<[bool; 2]>>,
    /// Every unperturbed capture's sampled frames: where the nominal future of streamed poses
    /// comes from ([`super::library`]).
    pub library: super::library::Library,
    /// Built on first use by [`Index::pooled`].
    pooled: OnceLock<Arc<Pooled>>,
    /// Per clip, built on its first use by [`Index::motion_at`].
    truths: Vec<OnceLock<crate::analysis::motion::WindowTruth>>,
}

/// The rig of every clip, solved once per distinct skeleton.
fn rigs_of(clips: &[ClipRecord]) -> Vec<Arc<super::Rig>> {
    let mut solved: Vec<(Arc<Skeleton>, Arc<super::Rig>)> = Vec::new();
    clips
        .iter()
        .map(|c| {
            let skel = &c.clip.skeleton;
            if let Some((_, r)) = solved
                .iter()
                .find(|(s, _)| Arc::ptr_eq(s, skel) || **s == **skel)
            {
                return r.clone();
            }
            let r = Arc::new(super::Rig::of(skel));
            solved.push((skel.clone(), r.clone()));
            r
        })
        .collect()
}

/// What decides an event's twin: its clip, frame and base clip name (labelled events only).
fn twin_key(e: &EventRecord) -> Option<(usize, usize, &str)> {
    let (base, _) = e.group.rsplit_once('@')?;
    e.labelled.then_some((e.clip, e.frame, base))
}

/// The unperturbed twin of event `e` (see [`Index::twins`]): the frame of the base capture
/// where the event clip's root path over the 10 frames before the push matches (within 1 cm on
/// average: before the push a simulated window is its base capture).
fn find_twin(
    clips: &[ClipRecord],
    by_name: &HashMap<&str, usize>,
    e: &EventRecord,
) -> Option<(usize, usize)> {
    let (base, _) = e.group.rsplit_once('@')?;
    let &b = by_name.get(base)?;
    let (bc, ec) = (&clips[b].clip, &clips[e.clip].clip);
    if b == e.clip
        || clips[b].topology != clips[e.clip].topology
        || (bc.frame_time - ec.frame_time).abs() > 1e-5
        || e.frame < 10
        || e.frame >= ec.frames()
    {
        return None;
    }
    let back = 10;
    let (d, f) = (back..bc.frames())
        .map(|f| {
            let d: f32 = (0..=back)
                .map(|k| (bc.root_translation[f - k] - ec.root_translation[e.frame - k]).length())
                .sum::<f32>()
                / (back + 1) as f32;
            (d, f)
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))?;
    (d < 0.01).then_some((b, f))
}

/// The subsets of `subsets` for one topology.
pub fn of_topology<'a>(
    subsets: &'a Subsets,
    topology: &'a str,
) -> impl Iterator<Item = (&'a SubsetKey, &'a Subset)> + 'a {
    subsets
        .iter()
        .filter(move |((t, _), _)| t == topology)
        .map(|((_, k), s)| (k, s))
}

/// For every joint of a mapping's target, the source joint whose momentum stands for it: its
/// partner, else the nearest ancestor's partner (a spine joint the other kind's shorter chain
/// lacks moves with its neighbours), else none.
fn joint_sources(r: &Retarget) -> Vec<Option<usize>> {
    (0..r.target.len())
        .map(|j| {
            let mut k = Some(j);
            while let Some(t) = k {
                if let Some(s) = r.source_of(t) {
                    return Some(s);
                }
                k = r.target.parents[t];
            }
            None
        })
        .collect()
}

/// Momenta below this (kg·m²/s) count as zero: their direction is noise.
pub const MIN_MOMENTUM: f32 = 1e-4;

impl Index {
    /// Builds the index from clips and events (events point into `clips`).
    pub fn build(clips: Vec<ClipRecord>, events: Vec<EventRecord>) -> Index {
        let mut skeletons = HashMap::new();
        for c in &clips {
            skeletons
                .entry(c.topology.clone())
                .or_insert_with(|| c.clip.skeleton.clone());
        }
        let packed: HashMap<String, Vec<usize>> = skeletons
            .iter()
            .map(|(k, s)| (k.clone(), massive_joints(s)))
            .collect();
        let mut subsets: BTreeMap<(String, SubsetKey), Subset> = BTreeMap::new();
        for (i, e) in events.iter().enumerate() {
            let c = &clips[e.clip];
            let joints = c.clip.joints();
            let s = subsets
                .entry((c.topology.clone(), e.key))
                .or_insert_with(|| Subset::new(joints, packed[&c.topology].clone()));
            s.push_event(i, |i, j| {
                e.momenta.get(i * joints + j).copied().unwrap_or(Vec3::ZERO)
            });
        }
        let rigs = rigs_of(&clips);
        let pose_features = {
            use rayon::prelude::*;
            events
                .par_iter()
                .map(|e| {
                    super::features::pose_features_with(&rigs[e.clip], &clips[e.clip].clip, e.frame)
                })
                .collect()
        };
        let balance = events
            .iter()
            .zip(&pose_features)
            .map(|(e, pose): (&EventRecord, &Vec<f32>)| {
                let c = &clips[e.clip];
                let dv = e.force_heading.normalize_or_zero() * e.impulse / c.mass.max(1.0);
                super::features::balance_features(&rigs[e.clip], pose, dv)
            })
            .collect();
        let twins: Vec<Option<(usize, usize)>> = {
            let labelled: std::collections::HashSet<usize> = events
                .iter()
                .filter(|e| e.labelled)
                .map(|e| e.clip)
                .collect();
            let by_name: HashMap<&str, usize> = clips
                .iter()
                .enumerate()
                .filter(|(i, _)| !labelled.contains(i))
                .map(|(i, c)| (c.name.as_str(), i))
                .collect();
            // One search per (clip, frame, base): replicated or repeated events share it.
            use rayon::prelude::*;
            let mut unique: Vec<usize> = Vec::new();
            let mut seen = std::collections::HashSet::new();
            for (i, e) in events.iter().enumerate() {
                if let Some(k) = twin_key(e)
                    && seen.insert(k)
                {
                    unique.push(i);
                }
            }
            let found: HashMap<_, _> = unique
                .par_iter()
                .filter_map(|&i| {
                    Some((
                        twin_key(&events[i])?,
                        find_twin(&clips, &by_name, &events[i]),
                    ))
                })
                .collect();
            events
                .iter()
                .map(|e| twin_key(e).and_then(|k| found.get(&k).copied().flatten()))
                .collect()
        };
        let twin_contacts = {
            use rayon::prelude::*;
            let is_twin: std::collections::HashSet<usize> =
                twins.iter().flatten().map(|&(c, _)| c).collect();
            (0..clips.len())
                .into_par_iter()
                .map(|c| {
                    if is_twin.contains(&c) {
                        super::continuation::contacts_of(&clips[c].clip, &rigs[c])
                    } else {
                        Vec::new()
                    }
                })
                .collect()
        };
        let clips_len = clips.len();
        let library = super::library::Library::build(&clips, &events, &rigs);
        Index {
            library,
            clips,
            events,
            subsets,
            skeletons,
            pose_features,
            balance,
            twins,
            truths: (0..clips_len).map(|_| OnceLock::new()).collect(),
            rigs,
            twin_contacts,
            pooled: OnceLock::new(),
        }
    }

    /// What stored clip `clip` shows over the `seconds` up to `frame`
    /// ([`crate::analysis::motion::WindowTruth`]; its label where it shows no other): the
    /// motion type of a played clip at its playhead, as the events were labelled
    /// ([`crate::store::prepare::EVENT_MOTION_S`]). The clip's flight and speed are worked out
    /// on its first call (forward kinematics of the clip: milliseconds) and kept.
    pub fn motion_at(&self, clip: usize, frame: usize, seconds: f32) -> MotionType {
        let rec = &self.clips[clip];
        self.truths[clip]
            .get_or_init(|| crate::analysis::motion::WindowTruth::of(&rec.clip))
            .before(rec.motion, frame, seconds)
    }

    /// The pooled subsets and mappings ([`Pooled`]), built on the first call (a remap of every
    /// event's momenta per kind: milliseconds on the sample database) and kept with this index.
    pub fn pooled(&self) -> &Pooled {
        self.pooled.get_or_init(|| Arc::new(self.build_pooled()))
    }

    /// The subsets retrieval searches: the kind's own, or every kind's remapped onto it.
    pub fn subsets_for(&self, pooled: bool) -> &Subsets {
        if pooled {
            &self.pooled().subsets
        } else {
            &self.subsets
        }
    }

    /// The mapping of kind `source` onto kind `target` for pooled retrieval; `None` for the same
    /// kind (or an unknown one). Builds [`Index::pooled`] when it is not yet built.
    pub fn pooled_retarget(&self, source: &str, target: &str) -> Option<&Retarget> {
        if source == target {
            return None;
        }
        self.pooled()
            .retargets
            .get(&(source.to_string(), target.to_string()))
            .map(|r| &**r)
    }

    fn build_pooled(&self) -> Pooled {
        let mut kinds: Vec<&String> = self.skeletons.keys().collect();
        kinds.sort();
        let mut retargets = HashMap::new();
        for &s in &kinds {
            for &t in &kinds {
                if s != t {
                    let r = Retarget::new(self.skeletons[s].clone(), self.skeletons[t].clone())
                        .at_source_size();
                    retargets.insert((s.clone(), t.clone()), Arc::new(r));
                }
            }
        }
        let mut subsets = Subsets::new();
        for &target in &kinds {
            let tj = self.skeletons[target].len();
            let target_packed = massive_joints(&self.skeletons[target]);
            // Per source kind: the source joint whose momentum stands for each target joint.
            let maps: HashMap<&String, Vec<Option<usize>>> = kinds
                .iter()
                .map(|&s| {
                    let map = if s == target {
                        (0..tj).map(Some).collect()
                    } else {
                        joint_sources(&retargets[&(s.clone(), target.clone())])
                    };
                    (s, map)
                })
                .collect();
            for (i, e) in self.events.iter().enumerate() {
                let c = &self.clips[e.clip];
                let map = &maps[&c.topology];
                let sj = c.clip.joints();
                let sub = subsets
                    .entry((target.clone(), e.key))
                    .or_insert_with(|| Subset::new(tj, target_packed.clone()));
                sub.push_event(i, |sample, joint| {
                    map[joint]
                        .and_then(|j| e.momenta.get(sample * sj + j).copied())
                        .unwrap_or(Vec3::ZERO)
                });
            }
        }
        Pooled { subsets, retargets }
    }

    /// Subsets of one topology.
    pub fn subsets_of<'a>(
        &'a self,
        topology: &'a str,
    ) -> impl Iterator<Item = (&'a SubsetKey, &'a Subset)> + 'a {
        of_topology(&self.subsets, topology)
    }

    /// Bytes of packed momentum data per event ([`Subset::lanes`]) for `joints` packed joints
    /// (those that carry mass).
    pub fn bytes_per_event(joints: usize) -> usize {
        SAMPLES_PER_MATCH * joints * LANES * std::mem::size_of::<f32>()
    }

    /// Heap bytes held for the events: their packed subset data, own momenta, groups and pose
    /// features.
    pub fn event_bytes(&self) -> usize {
        let packed: usize = self
            .subsets
            .values()
            .map(|s| s.lanes.len() * 4 + s.events.len() * 8)
            .sum();
        let own: usize = self
            .events
            .iter()
            .map(|e| e.momenta.len() * 12 + e.group.len() + std::mem::size_of::<EventRecord>())
            .sum();
        let pose: usize = self.pose_features.iter().map(|p| p.len() * 4 + 24).sum();
        packed + own + pose
    }

    /// Rough total of the index's heap bytes: [`Index::event_bytes`] and clip frames.
    pub fn heap_bytes(&self) -> usize {
        let clips: usize = self
            .clips
            .iter()
            .map(|c| {
                c.clip.rotations.len() * 16
                    + c.clip.root_translation.len() * 12
                    + c.clip.translations.as_ref().map_or(0, |t| t.len() * 12)
            })
            .sum();
        self.event_bytes() + clips + self.library.heap_bytes()
    }
}

/// The event-aligned momentum samples of a clip: heading-frame joint momenta
/// ([`crate::physics::momentum::clip_momenta`]), [`SAMPLES_PER_MATCH`] samples every 1/6 s from
/// `frame`. The store computes these at ingest; the engine's predictions go through the same
/// pipeline, so query and candidates are comparable.
pub fn event_momenta(
    body: &crate::physics::body::BodyModel,
    clip: &Clip,
    frame: usize,
) -> Vec<Vec3> {
    use crate::physics::momentum::{SAMPLE_INTERVAL, sampled_momenta};
    sampled_momenta(
        body,
        clip,
        frame as f32 * clip.frame_time,
        SAMPLE_INTERVAL,
        SAMPLES_PER_MATCH,
    )
    .values
}

/// A shared, atomically replaceable index: readers take a snapshot ([`IndexHandle::load`]) and
/// keep it for their whole query; [`IndexHandle::store`] swaps in a new one without blocking them.
#[derive(Debug)]
pub struct IndexHandle(ArcSwap<Index>);

impl IndexHandle {
    pub fn new(index: Index) -> Self {
        Self(ArcSwap::from_pointee(index))
    }
    /// A snapshot of the current index.
    pub fn load(&self) -> Arc<Index> {
        self.0.load_full()
    }
    /// Replaces the index; snapshots already taken stay valid.
    pub fn store(&self, index: Index) {
        self.0.store(Arc::new(index));
    }
}
