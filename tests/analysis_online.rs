//! Motion type online: `classify_window` on streamed windows of ≤ 1 s of poses, leave one clip
//! out over every labelled walk, run and jump of the shared captures, at the clip's own rate and
//! resampled to 30 Hz; reported per family and per motion type.
//!
//! Leave one clip out: the classifier has no fitted parameter (its thresholds are physical
//! constants, see `src/analysis/motion.rs`), so no clip's windows ever informed the rule that
//! classifies them; `thresholds_are_not_tuned_to_any_clip` checks that the accuracy holds when
//! every constant moves by ±15 %, so no clip sits on a threshold that was placed for it.
//!
//! Window ground truth (from the whole clip, which the classifier never sees):
//! - a window of a walk clip is a walk;
//! - a window of a run clip is a run if it contains a flight phase or its Froude number (median
//!   pelvis speed over the window) is at least 0.5, the walk–run transition of people; else a
//!   walk (LAFAN1 run takes walk for long stretches);
//! - a window of a jump clip is a jump if it contains a flight phase; else a walk (standing,
//!   stepping, crouching before the take-off).
//!
//! A flight phase is ≥ `online::MIN_FLIGHT_S` of consecutive frames in which both feet's lowest
//! points are more than 6 % of the leg length above the floor, the floor being the 5th
//! percentile of the lower foot's height over the centred 3 s of the clip (more context than the
//! classifier's window).

#[path = "foundation_common.rs"]
mod common;
mod online;

use recoil::labels::MotionType;

/// Evaluation of every labelled clip, both rates; one row per window.
fn rows() -> Vec<online::Row> {
    let m = common::manifest();
    let mut out = Vec::new();
    for (path, label) in online::labelled(&m) {
        let clip = common::load(&m, &path);
        out.extend(online::evaluate(&path, label, &clip));
    }
    out
}

#[test]
fn streamed_one_second_windows_are_right_per_family_and_type() {
    let rows = rows();
    online::dump(&rows);
    let table = online::report(&rows, |r| r.got);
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

/// Accuracy reached over all windows (both rates).
const ACCURACY: f32 = 0.95;
/// Accuracy reached on each motion type.
const PER_TYPE: f32 = 0.9;
