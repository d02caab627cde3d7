//! Motion type accuracy and the perturbation detector on the shared captures.

#[path = "foundation_common.rs"]
mod common;

use glam::Vec3;
use recoil::analysis::{self, DetectorConfig, motion};
use recoil::labels::{Direction, MotionType};
use recoil::mocap::kinematics::{self, forward_kinematics};
use recoil::physics::body::BodyModel;

/// The labelled clips: CMU by folder (all 30), LAFAN1 by the manifest (segment names checked
/// against foot contacts, see config/mocap-sample.toml).
fn labelled() -> Vec<(String, MotionType)> {
    let m = common::manifest();
    m.clips
        .iter()
        .filter_map(|e| {
            let p = e.path.to_string_lossy().to_string();
            let folder = ["walk", "run", "jump"]
                .into_iter()
                .find(|f| p.starts_with(&format!("cmu/{f}/")))
                .and_then(MotionType::parse);
            folder.or(e.motion).map(|t| (p, t))
        })
        .collect()
}

#[test]
fn motion_type_is_at_least_90_percent_right_with_a_confusion_table() {
    let m = common::manifest();
    let clips = labelled();
    assert!(clips.len() >= 39, "{} labelled clips", clips.len());
    let mut table = [[0usize; 3]; 3];
    for (path, truth) in &clips {
        let c = common::load(&m, path);
        let got = analysis::classify(&c);
        table[truth.index()][got.index()] += 1;
        if got != *truth {
            eprintln!(
                "miss: {path} is {truth}, classified {got} ({:?})",
                motion::features(&c)
            );
        }
    }
    eprintln!("truth \\ got   walk   run  jump");
    for t in MotionType::ALL {
        let r = table[t.index()];
        eprintln!("{:12} {:5} {:5} {:5}", t.as_str(), r[0], r[1], r[2]);
    }
    let mut families: std::collections::BTreeMap<String, (usize, usize)> = Default::default();
    for (path, truth) in &clips {
        let family = path.split('/').next().unwrap().to_string();
        let got = analysis::classify(&common::load(&m, path));
        let e = families.entry(family).or_default();
        e.0 += (got == *truth) as usize;
        e.1 += 1;
    }
    for (f, (r, n)) in &families {
        eprintln!(
            "family {f:14} {r}/{n} = {:.0} %",
            *r as f32 / *n as f32 * 100.0
        );
    }
    let right: usize = (0..3).map(|i| table[i][i]).sum();
    let acc = right as f32 / clips.len() as f32;
    eprintln!("accuracy {right}/{} = {:.1} %", clips.len(), acc * 100.0);
    assert!(acc >= 0.9, "accuracy {acc}");
    for t in MotionType::ALL {
        let r = table[t.index()];
        let n: usize = r.iter().sum();
        assert!(r[t.index()] * 10 >= n * 8, "{t}: {r:?}");
    }
}

#[test]
fn short_windows_at_30_and_120_hz_classify_like_their_clips() {
    // The engine classifies ~1.5 s of history. Steady gait windows must come out right at both
    // rates (120 Hz CMU walk and run; 30 fps LAFAN1 walk and run), including after resampling
    // a 120 Hz clip to 30 fps.
    let m = common::manifest();
    // (clip, type, where the 1 s window starts as a share of the clip). The middle second of
    // multipleActions1_subject1_run2 walks (no flight, Froude 0.17; tests/analysis_online.rs
    // counts it as walking), so its window is its last second, which runs.
    let cases = [
        ("cmu/walk/07_01.bvh", MotionType::Walk, 0.5),
        ("cmu/run/09_01.bvh", MotionType::Run, 0.5),
        (
            "lafan1/segments/walk3_subject1_walk2.bvh",
            MotionType::Walk,
            0.5,
        ),
        (
            "lafan1/segments/multipleActions1_subject1_run2.bvh",
            MotionType::Run,
            1.0,
        ),
    ];
    for (path, truth, at) in cases {
        let c = common::load(&m, path);
        let n = (1.0 / c.frame_time).round() as usize; // a 1 s window
        let s = ((c.frames() - n) as f32 * at) as usize;
        let w = c.slice(s, s + n);
        assert_eq!(motion::classify_window(&w), truth, "{path}");
        if c.fps() > 100.0 {
            let mut low = w.slice(0, 0);
            let j = w.joints();
            for f in (0..w.frames()).step_by(4) {
                low.root_translation.push(w.root_translation[f]);
                low.rotations
                    .extend_from_slice(&w.rotations[f * j..(f + 1) * j]);
            }
            low.frame_time = w.frame_time * 4.0;
            assert_eq!(motion::classify_window(&low), truth, "{path} at 30 fps");
        }
    }
}

/// Detections per file of the given paths (manifest options).
fn detect_all(filter: impl Fn(&str) -> bool) -> Vec<(String, f32, Vec<analysis::Detection>)> {
    let m = common::manifest();
    m.clips
        .iter()
        .map(|e| e.path.to_string_lossy().to_string())
        .filter(|p| filter(p))
        .map(|p| {
            let c = common::load(&m, &p);
            let body = BodyModel::default_for(&c.skeleton);
            let d = analysis::detect(&c, &body);
            (p, c.duration(), d)
        })
        .collect()
}

#[test]
fn clean_cmu_and_lafan1_walks_and_runs_have_no_false_alarms() {
    let clean = detect_all(|p| {
        p.starts_with("cmu/walk") || p.starts_with("cmu/run") || p.contains("/walk")
    });
    let (mut n, mut secs) = (0, 0.0);
    for (p, d, det) in &clean {
        assert!(det.is_empty(), "{p}: {det:?}");
        n += det.len();
        secs += d;
    }
    eprintln!("clean CMU walk/run + LAFAN1 walk: {n} detections in {secs:.0} s");
    // LAFAN1 runs turn sharply and jump obstacles (real external forces from the ground): count.
    let runs = detect_all(|p| {
        p.starts_with("lafan1")
            && (p.contains("_run") || p.contains("_jog"))
            && !p.contains("subject2_run")
    });
    let n: usize = runs.iter().map(|r| r.2.len()).sum();
    let secs: f32 = runs.iter().map(|r| r.1).sum();
    eprintln!(
        "LAFAN1 runs: {n} detections in {secs:.0} s = {:.2} per minute",
        n as f32 / secs * 60.0
    );
    assert!(n as f32 / secs * 60.0 < 5.0);
}

#[test]
fn lafan1_push_takes_have_pushes() {
    let takes = detect_all(|p| p.starts_with("lafan1/full/push"));
    assert_eq!(takes.len(), 3);
    let mut total = 0;
    for (p, d, det) in &takes {
        eprintln!("{p}: {} detections in {d:.0} s", det.len());
        for x in det {
            eprintln!(
                "    frame {:5} t {:6.2} s score {:5.1} a {:.2} m/s² from {:5} {:5.1} N·s {} at {}",
                x.frame, x.time, x.score, x.accel, x.direction, x.impulse, x.strength, x.exertion
            );
        }
        assert!(!det.is_empty(), "{p}: no push found");
        total += det.len();
    }
    assert!(total >= 5, "{total} pushes in the three push takes");
}

/// A clean clip with a velocity change `dv` (m/s, heading frame of frame `k`) added to its
/// root from frame `k`, ramping linearly over `ramp` seconds: a push of impulse m·|dv|.
fn shoved(c: &recoil::mocap::Clip, k: usize, dv: Vec3, ramp: f32) -> recoil::mocap::Clip {
    let mut c = c.clone();
    let p = forward_kinematics(&c);
    let dv = kinematics::headings(&c.skeleton, &p)[k].to_world_dir(dv);
    for f in k..c.frames() {
        let t = (f - k) as f32 * c.frame_time;
        let s = if t < ramp {
            t * t / (2.0 * ramp)
        } else {
            t - ramp / 2.0
        };
        c.root_translation[f] += dv * s;
    }
    c
}

#[test]
fn a_synthetic_shove_is_found_with_its_frame_and_direction() {
    // A clean CMU walk, plus 0.8 m/s over 0.1 s (56 N·s for 70 kg: strength C) from the right of
    // the walker (pushing towards its left: +X of the heading frame) at 1.3 s.
    let m = common::manifest();
    let clean = common::load(&m, "cmu/walk/07_03.bvh");
    let body = BodyModel::default_for(&clean.skeleton);
    let k = (1.3 / clean.frame_time) as usize;
    let ramp = 0.1;
    let c = shoved(&clean, k, Vec3::X * 0.8, ramp);
    let det = analysis::detect(&c, &body);
    assert_eq!(det.len(), 1, "{det:?}");
    let d = det[0];
    let centre = k + (ramp / 2.0 / c.frame_time) as usize;
    // The push lands at its start (the onset), the acceleration peaks in its middle.
    assert!(d.frame.abs_diff(k) <= 2, "onset {} vs {k}", d.frame);
    assert!(
        d.peak_frame.abs_diff(centre) <= 6,
        "peak {} vs {centre}",
        d.peak_frame
    );
    assert_eq!(d.direction, Direction::Right, "{d:?}");
    assert!(
        (40.0..80.0).contains(&d.impulse),
        "impulse {} (56 N·s applied)",
        d.impulse
    );
    // The same push in a 1.5 s window of the engine, with the clip's own noise level.
    let cfg = DetectorConfig::default();
    let noise = analysis::perturbation::noise_level(&clean, &body, &cfg);
    let n = (1.5 / c.frame_time) as usize;
    let w = c.slice(centre - n / 2, centre + n / 2);
    let got = analysis::detect_window(&w, &body, &cfg, noise).expect("window detection");
    assert!(got.frame.abs_diff(n / 2 - (centre - k)) <= 2, "{got:?}");
    assert!(
        analysis::detect_window(
            &clean.slice(centre - n / 2, centre + n / 2),
            &body,
            &cfg,
            noise
        )
        .is_none()
    );
}

#[test]
fn sensitivity_to_synthetic_shoves() {
    // Detection rate of shoves added to clean walks and runs (4 directions, 0.1 s), by size:
    // a table for the report, and the floor the detector must keep.
    let m = common::manifest();
    let clips = [
        "cmu/walk/07_03.bvh",
        "cmu/walk/12_01.bvh",
        "lafan1/segments/walk3_subject1_walk2.bvh",
        "lafan1/segments/multipleActions1_subject1_run2.bvh",
    ];
    let cfg = DetectorConfig::default();
    eprintln!("dv (m/s)  impulse (N·s)  found / tried  right direction");
    let mut found_at = std::collections::BTreeMap::new();
    for dv in [0.3f32, 0.5, 0.7, 0.9, 1.2] {
        let (mut tried, mut found, mut right) = (0, 0, 0);
        for path in clips {
            let c = common::load(&m, path);
            let body = BodyModel::default_for(&c.skeleton);
            let k = c.frames() / 2;
            for dir in Direction::ALL {
                let d = shoved(&c, k, dir.unit_force() * dv, 0.1);
                let det = analysis::detect_with(&d, &body, &cfg);
                tried += 1;
                if let Some(x) = det
                    .iter()
                    .find(|x| x.frame.abs_diff(k) as f32 * c.frame_time < 0.2)
                {
                    found += 1;
                    right += usize::from(x.direction == *dir);
                }
            }
        }
        eprintln!(
            "{dv:8.1} {:14.0} {found:7} / {tried:<5} {right:9}",
            dv * 70.0
        );
        found_at.insert((dv * 10.0) as i32, (found, tried, right));
    }
    // Measured: 0/16 at 0.3 m/s, 4/16 at 0.5, 12/16 at 0.7, 13/16 at 0.9, 14/16 at 1.2; every
    // shove found is given its true direction.
    let (found, tried, right) = found_at[&12];
    assert!(
        found * 4 >= tried * 3 && right == found,
        "1.2 m/s: {found}/{tried}, {right} right"
    );
    let (found, _, _) = found_at[&3];
    assert!(
        found <= 2,
        "0.3 m/s shoves are below gait noise, yet {found} were found"
    );
}
