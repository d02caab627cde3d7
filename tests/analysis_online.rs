//! Motion type online: `classify_window` on streamed windows of ≤ 1 s of poses, leave one clip
//! out over every labelled walk, run and jump of the shared captures, at the clip's own rate and
//! resampled to 30 Hz; reported per family and per motion type.
//!
//! Leave one clip out: the window rule's thresholds are physical constants (see
//! `src/analysis/motion.rs`), not fitted to these clips, so no clip's windows informed the rule
//! that classifies them. The one constant placed from data, `JUMP_RISE` (between CMU and LAFAN1
//! 2 s windows), is dropped in `thresholds_are_not_tuned_to_any_clip`, which also checks that
//! the accuracy holds when every constant moves by ±15 %: no clip sits on a threshold placed
//! for it.
//!
//! Window ground truth (from the whole clip, which the classifier never sees):
//! `recoil::analysis::motion::WindowTruth`, which `recoil eval` scores the engine against too:
//! - a window of a walk clip is a walk;
//! - a window of a run clip is a run if it contains a flight phase or its Froude number (median
//!   pelvis speed over the window) is at least 0.5, the walk–run transition of people; else a
//!   walk (LAFAN1 run takes walk for long stretches);
//! - a window of a jump clip is a jump if it contains a flight phase; else a walk (standing,
//!   stepping, crouching before the take-off).
//!
//! A flight phase is ≥ `motion::MIN_FLIGHT_S` of consecutive frames in which both feet's lowest
//! points are more than 6 % of the leg length above the floor, the floor being the 5th
//! percentile of the lower foot's height over the centred 3 s of the clip (more context than the
//! classifier's window).

#[path = "foundation_common.rs"]
mod common;
mod online;

use std::sync::OnceLock;

use recoil::analysis::{Thresholds, classify_features_with};
use recoil::labels::MotionType;

/// Evaluation of every labelled clip, both rates; one row per window (computed once).
fn rows() -> &'static [online::Row] {
    static ROWS: OnceLock<Vec<online::Row>> = OnceLock::new();
    ROWS.get_or_init(|| {
        let m = common::manifest();
        let mut out = Vec::new();
        for (path, label) in online::labelled(&m) {
            let clip = common::load(&m, &path);
            out.extend(online::evaluate(&path, label, &clip));
        }
        out
    })
}

/// Accuracy reached over all windows (both rates); measured 97.0 %.
const ACCURACY: f32 = 0.96;
/// Accuracy reached on each motion type and on each rate; measured ≥ 93 %.
const PER_TYPE: f32 = 0.9;

#[test]
fn streamed_one_second_windows_are_right_per_family_and_type() {
    let rows = rows();
    online::dump(rows);
    for hz in [30, 120] {
        let at: Vec<online::Row> = rows.iter().filter(|r| r.hz == hz).cloned().collect();
        eprintln!("\n{hz} Hz streams:");
        let t = online::report(&at, |r| r.got);
        let acc = t.right as f32 / t.total as f32;
        eprintln!("{hz} Hz: {}/{} = {:.1} %", t.right, t.total, acc * 100.0);
        assert!(acc >= PER_TYPE, "{hz} Hz: {acc}");
    }
    eprintln!("\nall windows (own rate and 30 Hz):");
    let table = online::report(rows, |r| r.got);
    let acc = table.right as f32 / table.total as f32;
    eprintln!(
        "overall {}/{} = {:.1} %",
        table.right,
        table.total,
        acc * 100.0
    );
    assert!(table.total > 1500, "{} windows", table.total);
    assert!(acc >= ACCURACY, "online accuracy {acc}");
    for t in MotionType::ALL {
        let (r, n) = table.per_type[t.index()];
        assert!(r as f32 >= PER_TYPE * n as f32, "{t}: {r}/{n}");
    }
}

#[test]
fn thresholds_are_not_tuned_to_any_clip() {
    let rows = rows();
    let base = Thresholds::default();
    let accuracy = |t: &Thresholds| {
        let right = rows
            .iter()
            .filter(|r| classify_features_with(&r.features, t) == r.truth)
            .count();
        right as f32 / rows.len() as f32
    };
    let mut variants = vec![(
        "no rise rule".to_string(),
        Thresholds {
            jump_rise: f32::INFINITY,
            ..base
        },
    )];
    for k in [0.85, 1.15] {
        let mut each = [base; 6];
        each[0].jump_rise *= k;
        each[1].jump_flight_s *= k;
        each[2].min_flight_s *= k;
        each[3].in_place_speed *= k;
        each[4].run_froude *= k;
        each[5].hop_froude *= k;
        let names = [
            "jump_rise",
            "jump_flight_s",
            "min_flight_s",
            "in_place",
            "froude",
            "hop_froude",
        ];
        variants.extend(
            names
                .iter()
                .zip(each)
                .map(|(n, t)| (format!("{n} x{k}"), t)),
        );
    }
    for (name, t) in &variants {
        let acc = accuracy(t);
        eprintln!("{name:22} {:.1} %", acc * 100.0);
        assert!(acc >= 0.95, "{name}: {acc}");
    }
}

/// Cost of one `classify_window` on 1 s of the 43-joint CMU skeleton at 120 Hz. Run in release:
/// `cargo test --release --test analysis_online -- --ignored --nocapture classify_window_cost`.
#[test]
#[ignore = "timing; run in release"]
fn classify_window_cost() {
    let m = common::manifest();
    let clip = common::load(&m, "cmu/walk/07_01.bvh");
    let n = (1.0 / clip.frame_time).round() as usize;
    let w = clip.slice(0, n);
    eprintln!("{} joints, {} frames", w.joints(), w.frames());
    let reps = 2000;
    let t = std::time::Instant::now();
    for _ in 0..reps {
        std::hint::black_box(recoil::analysis::classify_window(std::hint::black_box(&w)));
    }
    let us = t.elapsed().as_secs_f64() * 1e6 / reps as f64;
    eprintln!("classify_window: {us:.1} µs per 1 s window");
    let time = |name: &str, f: &dyn Fn()| {
        let t = std::time::Instant::now();
        for _ in 0..reps {
            f();
        }
        let us = t.elapsed().as_secs_f64() * 1e6 / reps as f64;
        eprintln!("  {name}: {us:.1} µs");
    };
    use recoil::mocap::{kinematics, names, roles};
    let p = kinematics::forward_kinematics(&w);
    time("fk", &|| {
        std::hint::black_box(kinematics::forward_kinematics(&w));
    });
    time("headings", &|| {
        std::hint::black_box(kinematics::headings(&w.skeleton, &p));
    });
    time("roles::solve", &|| {
        std::hint::black_box(roles::solve(&w.skeleton));
    });
    time("names::roles", &|| {
        std::hint::black_box(names::roles(&w.skeleton));
    });
    time("leg_length", &|| {
        std::hint::black_box(roles::leg_length(&w.skeleton));
    });
    time("foot_heights", &|| {
        std::hint::black_box(recoil::analysis::motion::foot_heights(&w, &p));
    });
}
