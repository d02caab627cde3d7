//! The nominal future of streamed poses from the motion library ([`recoil::engine::library`]),
//! on real CMU and LAFAN1 walks and LAFAN1 runs, leave one clip out: with 0.6 s of history (less than a gait
//! cycle, so there is no cycle to repeat), what the nearest other capture did next is nearer the
//! held-out clip's own next 1.5 s than constant velocities are, for walks and for runs, and the
//! held-out clip is never the match. Given the path the held-out clip's root takes (a client's
//! intended path), the match goes that way, and predicts its pose better too. Of the nearest
//! rows of three other captures, the one whose next second agrees best with the others'
//! predicts the held-out clip better than the nearest row alone.

use std::sync::Arc;

use recoil::engine::eval::metrics;
use recoil::engine::index::ClipRecord;
use recoil::engine::{Index, Rig, library, nominal, predict};
use recoil::labels::MotionType;
use recoil::mocap::Clip;
use recoil::physics::body::BodyModel;

#[path = "foundation_common.rs"]
mod common;

/// (path, motion): CMU's walks (their runs last 1.2 s: too short here) and LAFAN1's clean walk
/// and run segments, loaded as config/mocap-sample.toml says.
const CLIPS: [(&str, MotionType); 18] = [
    ("cmu/walk/02_01.bvh", MotionType::Walk),
    ("cmu/walk/07_01.bvh", MotionType::Walk),
    ("cmu/walk/07_02.bvh", MotionType::Walk),
    ("cmu/walk/07_03.bvh", MotionType::Walk),
    ("cmu/walk/07_06.bvh", MotionType::Walk),
    ("cmu/walk/07_12.bvh", MotionType::Walk),
    ("cmu/walk/08_01.bvh", MotionType::Walk),
    ("cmu/walk/08_02.bvh", MotionType::Walk),
    ("cmu/walk/08_03.bvh", MotionType::Walk),
    ("cmu/walk/12_01.bvh", MotionType::Walk),
    ("lafan1/segments/walk1_subject1_walk2.bvh", MotionType::Walk),
    ("lafan1/segments/walk2_subject1_walk.bvh", MotionType::Walk),
    ("lafan1/segments/walk3_subject1_walk2.bvh", MotionType::Walk),
    (
        "lafan1/segments/multipleActions1_subject1_run.bvh",
        MotionType::Run,
    ),
    (
        "lafan1/segments/multipleActions1_subject1_run2.bvh",
        MotionType::Run,
    ),
    (
        "lafan1/segments/multipleActions1_subject1_run3.bvh",
        MotionType::Run,
    ),
    (
        "lafan1/segments/obstacles2_subject2_run.bvh",
        MotionType::Run,
    ),
    ("lafan1/segments/run2_subject4_run2.bvh", MotionType::Run),
];

/// The index of [`CLIPS`] (no events: every clip is in the motion library).
fn library_index() -> Index {
    let manifest = common::manifest();
    let clips: Vec<ClipRecord> = CLIPS
        .iter()
        .enumerate()
        .map(|(i, (rel, motion))| {
            let clip = common::load(&manifest, rel);
            ClipRecord {
                id: i as i64 + 1,
                name: rel.to_string(),
                topology: clip.skeleton.topology_id(),
                motion: *motion,
                clip: Arc::new(clip),
                mass: 70.0,
                height: 1.78,
            }
        })
        .collect();
    Index::build(clips, Vec::new())
}

/// One held-out push of [`for_each_push`], at frame `p` of clip `clip`: the clip's `history` s
/// before it (`hist`, the push on its last frame `last`) and its own `window` s from it
/// (`truth`).
struct HeldOut<'a> {
    clip: usize,
    p: usize,
    rec: &'a ClipRecord,
    rig: &'a Rig,
    joints: &'a [usize],
    hist: Clip,
    last: usize,
    truth: Clip,
}

impl HeldOut<'_> {
    /// 0 for a CMU walk, 1 for a LAFAN1 walk, 2 for a LAFAN1 run.
    fn family(&self) -> usize {
        match (self.rec.name.starts_with("cmu/"), self.rec.motion) {
            (true, _) => 0,
            (false, MotionType::Walk) => 1,
            _ => 2,
        }
    }

    /// The guessed future over the push's window: what match `m` did next
    /// ([`library::continue_onto`], the held-out clip excluded), with `plan` matched to.
    fn guess(&self, index: &Index, m: library::Match, plan: Option<library::Plan>) -> Clip {
        let (last, n) = (self.last, self.truth.frames());
        let held_out = |i: usize| i == self.clip;
        library::continue_onto(
            index,
            self.hist.clone(),
            last,
            n,
            self.rig,
            &self.rec.topology,
            m,
            &held_out,
            plan,
            0.12,
        )
        .slice(last, last + n)
    }
}

/// Calls `f` for a push every 0.4 s from `history` s into each clip of `index` that `wanted`
/// lets through, 40 at most a clip, while `window` s of the clip follow.
fn for_each_push(
    index: &Index,
    (history, window): (f32, f32),
    wanted: impl Fn(&ClipRecord) -> bool,
    mut f: impl FnMut(HeldOut),
) {
    for (c, rec) in index.clips.iter().enumerate().filter(|(_, r)| wanted(r)) {
        let clip = &rec.clip;
        let dt = clip.frame_time;
        let rig = Rig::of(&clip.skeleton);
        let joints: Vec<usize> = BodyModel::default_for(&clip.skeleton)
            .massive_joints()
            .collect();
        let (h, n) = ((history / dt) as usize, (window / dt).round() as usize + 1);
        let mut p = h;
        let mut pushes = 0;
        while p + n < clip.frames() && pushes < 40 {
            pushes += 1;
            let hist = clip.slice(p - h, p + 1);
            f(HeldOut {
                clip: c,
                p,
                rec,
                rig: &rig,
                joints: &joints,
                last: hist.frames() - 1,
                hist,
                truth: clip.slice(p, p + n),
            });
            p += (0.4 / dt) as usize;
        }
    }
}

#[test]
fn the_nearest_other_capture_predicts_a_held_out_walk_or_run() {
    let index = library_index();
    let kinds: std::collections::BTreeSet<String> =
        index.clips.iter().map(|c| c.topology.clone()).collect();
    assert_eq!(kinds.len(), 2, "CMU and LAFAN1 are two skeleton kinds");
    for k in &kinds {
        assert!(
            index.library.rows(k) > 200,
            "{k}: {}",
            index.library.rows(k)
        );
    }
    let (history, window) = (0.6, 1.5);
    // (library, constant velocities) error sums and counts: CMU walks, LAFAN1 walks, LAFAN1
    // runs.
    let mut sums = [[0.0f32; 2]; 3];
    let mut counts = [0usize; 3];
    for_each_push(
        &index,
        (history, window),
        |_| true,
        |push| {
            let HeldOut {
                clip: c,
                rec,
                rig,
                joints,
                ref hist,
                last,
                ref truth,
                ..
            } = push;
            let n = truth.frames();
            let family = push.family();
            let q = library::features(rig, hist, last);
            let m = index
                .library
                .nearest(&rec.topology, &q, &|i| i == c)
                .expect("a match in the other clips");
            assert_ne!(m.clip, c, "the held-out clip was matched");
            let matched = push.guess(&index, m, None);
            let constant = predict::extrapolate(hist, n, 0.3).slice(last, last + n);
            sums[family][0] += metrics::mpjpe_cm(&matched, truth, joints);
            sums[family][1] += metrics::mpjpe_cm(&constant, truth, joints);
            counts[family] += 1;
        },
    );
    // The steady CMU walks are predicted within a few centimetres; LAFAN1's actors turn, slow
    // down and look around, and the nearest other take knows less of what comes next (measured
    // on this set: CMU walks 3.0 against 12.7 cm, LAFAN1 walks 8.1 against 9.5 cm, LAFAN1 runs
    // 13.3 against 17.2 cm).
    let most = [0.5, 1.0, 0.85];
    for (family, name) in ["CMU walks", "LAFAN1 walks", "LAFAN1 runs"]
        .iter()
        .enumerate()
    {
        let n = counts[family] as f32;
        let (lib, vel) = (sums[family][0] / n, sums[family][1] / n);
        eprintln!(
            "{name}: {} pushes, MPJPE over {window} s: library {lib:.2} cm, constant velocities \
             {vel:.2} cm",
            counts[family]
        );
        assert!(counts[family] >= 10, "{name}: {} pushes", counts[family]);
        assert!(
            lib < most[family] * vel,
            "{name}: library {lib} cm vs {vel} cm (at most {}×)",
            most[family]
        );
    }
}

#[test]
fn a_planned_path_is_matched_with_a_capture_that_goes_that_way() {
    let index = library_index();
    let (history, window) = (0.6, 1.5);
    // (unplanned, planned) sums of root error and MPJPE, and counts: LAFAN1 walks, LAFAN1 runs
    // (their actors turn, stop and start; CMU's walks go straight).
    let mut root = [[0.0f32; 2]; 2];
    let mut pose = [[0.0f32; 2]; 2];
    let mut counts = [0usize; 2];
    let lafan1 = |rec: &ClipRecord| !rec.name.starts_with("cmu/");
    for_each_push(&index, (history, window), lafan1, |push| {
        let HeldOut {
            clip: c,
            p,
            rec,
            rig,
            joints,
            ref hist,
            last,
            ref truth,
        } = push;
        let clip = &rec.clip;
        let dt = clip.frame_time;
        let family = usize::from(rec.motion == MotionType::Run);
        let held_out = |i: usize| i == c;
        // The client's plan: where the clip's own root goes, every 0.1 s.
        let path: Vec<nominal::PathPoint> = (1..=((window / 0.1).round() as usize))
            .map(|k| {
                let t = k as f32 * 0.1;
                nominal::PathPoint {
                    time: t,
                    position: clip.root_translation
                        [(p + (t / dt).round() as usize).min(clip.frames() - 1)],
                }
            })
            .collect();
        let plan = library::Plan {
            path: &path,
            from: last,
            now: hist.root_translation[last],
        };
        for (k, plan) in [None, Some(plan)].into_iter().enumerate() {
            let m = index
                .library
                .match_frame(&rec.topology, rig, hist, last, plan, &held_out)
                .expect("a match in the other clips");
            assert_ne!(m.clip, c, "the held-out clip was matched");
            let guess = push.guess(&index, m, plan);
            root[family][k] += metrics::root_error_cm(&guess, truth);
            pose[family][k] += metrics::mpjpe_cm(&guess, truth, joints);
        }
        counts[family] += 1;
    });
    for (family, name) in ["LAFAN1 walks", "LAFAN1 runs"].iter().enumerate() {
        let n = counts[family] as f32;
        let [r0, r1] = root[family].map(|s| s / n);
        let [m0, m1] = pose[family].map(|s| s / n);
        eprintln!(
            "{name}: {} pushes over {window} s: root {r0:.1} -> {r1:.1} cm, MPJPE {m0:.2} -> \
             {m1:.2} cm (unplanned -> planned)",
            counts[family]
        );
        assert!(counts[family] >= 10, "{name}: {} pushes", counts[family]);
        // The guessed root goes the planned way (before the path itself is put on it; measured
        // on this set: LAFAN1 walks 28.0 -> 21.9 cm, runs 75.8 -> 62.8 cm; MPJPE 8.05 -> 7.77
        // and 13.15 -> 13.07 cm) ...
        assert!(
            r1 < 0.9 * r0,
            "{name}: root {r1} cm planned against {r0} cm"
        );
        // ... and a capture that goes that way moves more like the held-out clip.
        assert!(m1 < m0, "{name}: MPJPE {m1} cm planned against {m0} cm");
    }
}

#[test]
fn the_capture_the_nearest_three_agree_on_predicts_a_held_out_walk_or_run_better() {
    let index = library_index();
    let (history, window) = (0.6, 1.5);
    let cfg = predict::PredictConfig::default();
    assert_eq!(cfg.library_consensus, 3, "the default this test measures");
    // (nearest row, consensus) MPJPE sums and counts: CMU walks, LAFAN1 walks, LAFAN1 runs;
    // and how often the two differ.
    let mut sums = [[0.0f32; 2]; 3];
    let mut counts = [0usize; 3];
    let mut changed = 0;
    for_each_push(
        &index,
        (history, window),
        |_| true,
        |push| {
            let HeldOut {
                clip: c,
                rec,
                rig,
                joints,
                ref hist,
                last,
                ref truth,
                ..
            } = push;
            let family = push.family();
            let held_out = |i: usize| i == c;
            let near = index.library.match_frame_k(
                &rec.topology,
                rig,
                hist,
                last,
                None,
                cfg.library_consensus,
                &held_out,
            );
            assert_eq!(near.len(), 3, "three captures other than the held-out one");
            assert!(
                near.iter().all(|(_, m)| m.clip != c),
                "the held-out clip was matched"
            );
            let clips: std::collections::BTreeSet<usize> =
                near.iter().map(|(_, m)| m.clip).collect();
            assert_eq!(clips.len(), 3, "three different captures");
            assert!(near.windows(2).all(|w| w[0].0 <= w[1].0), "nearest first");
            let nearest = index
                .library
                .match_frame(&rec.topology, rig, hist, last, None, &held_out)
                .expect("a match");
            assert_eq!(nearest, near[0].1, "the first of three is the nearest");
            let agreed = library::consensus(&index, &near, cfg.library_consensus_weight)
                .expect("a consensus");
            changed += usize::from(agreed != nearest);
            for (k, m) in [nearest, agreed].into_iter().enumerate() {
                let guess = push.guess(&index, m, None);
                sums[family][k] += metrics::mpjpe_cm(&guess, truth, joints);
            }
            counts[family] += 1;
        },
    );
    let total: usize = counts.iter().sum();
    let [before, after] = [0, 1].map(|k| sums.iter().map(|s| s[k]).sum::<f32>() / total as f32);
    for (family, name) in ["CMU walks", "LAFAN1 walks", "LAFAN1 runs"]
        .iter()
        .enumerate()
    {
        let n = counts[family] as f32;
        eprintln!(
            "{name}: {} pushes, MPJPE over {window} s: nearest {:.2} cm, agreed {:.2} cm",
            counts[family],
            sums[family][0] / n,
            sums[family][1] / n
        );
    }
    eprintln!("all: {total} pushes, {changed} changed, {before:.2} -> {after:.2} cm");
    // Measured on this set: 105 of 235 changed; CMU walks 3.12 -> 2.96, LAFAN1 walks 8.05 ->
    // 7.52 cm, but LAFAN1 runs 13.15 -> 13.47 cm (five run takes: a run's three nearest other
    // takes are few and far); all 9.54 -> 9.40 cm.
    assert!(
        changed * 5 >= total,
        "the agreement chose another capture {changed} of {total} times"
    );
    assert!(
        after < before,
        "MPJPE {after} cm agreed against {before} cm nearest"
    );
}

/// A body of another size moving alike (a child's walk is an adult's shrunk, at the same
/// Froude number: lengths × k, times × √k) is matched as the adult would be, and follows what
/// the match did at its own size and pace. Before the library compared bodies by Froude number,
/// a child's walk at 0.6 of the size was matched by its metres against adult rows (the adult
/// walks nearest 1.1 m/s, shrunk to 0.65 m/s) and slowed to a shuffle: the root's error over
/// the window, in leg lengths, several times the adult's.
#[test]
fn a_smaller_body_moving_alike_is_matched_as_its_adult_and_keeps_its_pace() {
    let index = library_index();
    let (history, window) = (0.6, 1.5);
    let k = 0.6f32;
    // Root error sums (fraction of the leg), adult and child, and matches in common.
    let (mut adult, mut child, mut same, mut n) = (0.0f32, 0.0f32, 0usize, 0usize);
    let root_error = |a: &Clip, b: &Clip| -> f32 {
        let f = a.frames().min(b.frames());
        (0..f)
            .map(|i| {
                let (d0, d1) = (
                    a.root_translation[i] - a.root_translation[0],
                    b.root_translation[i] - b.root_translation[0],
                );
                (d0 - d1).with_y(0.0).length()
            })
            .sum::<f32>()
            / f as f32
    };
    for_each_push(
        &index,
        (history, window),
        |_| true,
        |push| {
            let HeldOut {
                clip: c,
                rec,
                rig,
                ref hist,
                last,
                ref truth,
                ..
            } = push;
            let held_out = |i: usize| i == c;
            let m = index
                .library
                .match_frame(&rec.topology, rig, hist, last, None, &held_out)
                .expect("a match");
            let guess = push.guess(&index, m, None);
            adult += root_error(&guess, truth) / rig.leg_length;
            // The same moments, shrunk.
            let small = |c: &Clip| {
                let mut c = c.clone();
                c.scale(k);
                c.frame_time *= k.sqrt();
                c
            };
            let (hist, truth) = (small(hist), small(truth));
            let small_rig = Rig::of(&hist.skeleton);
            assert!((small_rig.leg_length - k * rig.leg_length).abs() < 1e-3);
            let ms = index
                .library
                .match_frame(&rec.topology, &small_rig, &hist, last, None, &held_out)
                .expect("a match");
            same += usize::from(ms.clip == m.clip && ms.frame.abs_diff(m.frame) <= 2);
            let guess = library::continue_onto(
                &index,
                hist.clone(),
                last,
                truth.frames(),
                &small_rig,
                &rec.topology,
                ms,
                &held_out,
                None,
                0.12,
            )
            .slice(last, last + truth.frames());
            assert_eq!(guess.frame_time, truth.frame_time);
            child += root_error(&guess, &truth) / small_rig.leg_length;
            n += 1;
        },
    );
    let (adult, child) = (adult / n as f32, child / n as f32);
    eprintln!(
        "{n} pushes: the same row matched {same} times; root error over {window} s {:.1} % of \
         the leg for the adult, {:.1} % for the child at {k} of its size",
        adult * 100.0,
        child * 100.0
    );
    assert!(same * 5 >= n * 4, "the same match in {same} of {n}");
    assert!(
        child < 1.1 * adult + 0.01,
        "the child's root off by {child} legs against the adult's {adult}"
    );
}
