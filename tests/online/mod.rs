//! Streamed-window evaluation of the online motion type (see tests/analysis_online.rs for the
//! ground-truth rule).

use std::collections::BTreeMap;

use recoil::analysis::motion::{self, MotionFeatures};
use recoil::labels::MotionType;
use recoil::mocap::Clip;
use recoil::mocap::kinematics::forward_kinematics;
use recoil::mocap::manifest::Manifest;

/// Shortest flight phase of the ground truth (s): 2 frames at 30 Hz.
pub const MIN_FLIGHT_S: f32 = 0.05;
/// Streamed window length (s).
pub const WINDOW_S: f32 = 1.0;
/// Time between classified windows (s).
pub const HOP_S: f32 = 0.25;
/// Froude number at and above which a window of a run clip is a run without a flight phase.
pub const TRUTH_FROUDE: f32 = 0.5;
/// Share of the leg length above the local floor at which a foot is off the ground.
pub const TRUTH_CONTACT: f32 = 0.06;

/// One classified window.
#[derive(Clone, Debug)]
pub struct Row {
    pub family: String,
    pub clip: String,
    pub label: MotionType,
    pub hz: u32,
    pub start_s: f32,
    pub truth: MotionType,
    pub got: MotionType,
    pub features: MotionFeatures,
}

/// The labelled clips (relative path, clip label): CMU by folder, the others by the manifest.
pub fn labelled(m: &Manifest) -> Vec<(String, MotionType)> {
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

/// Every `step`-th frame of a clip (frame time times `step`).
pub fn resample(c: &Clip, step: usize) -> Clip {
    let j = c.joints();
    let mut out = c.slice(0, 0);
    for f in (0..c.frames()).step_by(step) {
        out.root_translation.push(c.root_translation[f]);
        out.rotations
            .extend_from_slice(&c.rotations[f * j..(f + 1) * j]);
        if let (Some(o), Some(t)) = (out.translations.as_mut(), c.translations.as_ref()) {
            o.extend_from_slice(&t[f * j..(f + 1) * j]);
        }
    }
    out.frame_time = c.frame_time * step as f32;
    out
}

/// Per native frame: is it inside a flight phase of the ground truth; and the pelvis's
/// horizontal speed over the leg length (1/s).
fn truth_frames(clip: &Clip) -> (Vec<bool>, Vec<f32>, f32) {
    let poses = forward_kinematics(clip);
    let feet = motion::foot_heights(clip, &poses);
    let leg = motion::leg_length(&clip.skeleton).unwrap_or(0.9);
    let n = clip.frames();
    let dt = clip.frame_time;
    let lower: Vec<f32> = (0..n).map(|f| feet[0][f].min(feet[1][f])).collect();
    let half = (1.5 / dt).round() as usize;
    let stride = ((0.1 / dt).round() as usize).max(1);
    let mut floor = vec![0.0; n];
    for s in (0..n).step_by(stride) {
        let c = (s + stride / 2).min(n - 1);
        let seg = &lower[c.saturating_sub(half)..(c + half + 1).min(n)];
        let fl = recoil::analysis::signal::quantile(seg, 0.05);
        floor[s..(s + stride).min(n)].fill(fl);
    }
    let up: Vec<bool> = (0..n)
        .map(|f| lower[f] > floor[f] + TRUTH_CONTACT * leg)
        .collect();
    let min_run = (MIN_FLIGHT_S / dt).round().max(1.0) as usize;
    let mut flight = vec![false; n];
    let mut f = 0;
    while f < n {
        let e = (f..n).find(|&k| !up[k]).unwrap_or(n);
        if e - f >= min_run {
            flight[f..e].fill(true);
        }
        f = e.max(f + 1);
    }
    let pelvis = recoil::mocap::roles::solve(&clip.skeleton).pelvis;
    let speed: Vec<f32> = (0..n)
        .map(|f| {
            let (a, b) = (f.saturating_sub(1), (f + 1).min(n - 1));
            let d = poses.position(b, pelvis) - poses.position(a, pelvis);
            glam::Vec2::new(d.x, d.z).length() / (dt * (b - a).max(1) as f32) / leg
        })
        .collect();
    (flight, speed, leg)
}

/// The ground truth of native frames `a..b` of a clip labelled `label`.
fn truth(label: MotionType, flight: &[bool], speed: &[f32], leg: f32) -> MotionType {
    let flies = flight.iter().any(|&x| x);
    let v = recoil::analysis::signal::quantile(speed, 0.5);
    let froude = v * v * leg / 9.81;
    match label {
        MotionType::Walk => MotionType::Walk,
        MotionType::Run if flies || froude >= TRUTH_FROUDE => MotionType::Run,
        MotionType::Jump if flies => MotionType::Jump,
        _ => MotionType::Walk,
    }
}

/// Classifies the streamed windows of a clip at its own rate and at 30 Hz.
pub fn evaluate(path: &str, label: MotionType, clip: &Clip) -> Vec<Row> {
    let (flight, speed, leg) = truth_frames(clip);
    let family = path.split('/').next().unwrap().to_string();
    let native = clip.frame_time;
    let step = ((1.0 / 30.0) / native).round().max(1.0) as usize;
    let mut streams = vec![(1usize, clip.clone())];
    if step > 1 {
        streams.push((step, resample(clip, step)));
    }
    let mut out = Vec::new();
    for (k, s) in streams {
        let w = (WINDOW_S / s.frame_time).round() as usize;
        let hop = ((HOP_S / s.frame_time).round() as usize).max(1);
        let mut end = w;
        while end <= s.frames() {
            let win = s.slice(end - w, end);
            let features = recoil::analysis::window::window_features(&win);
            let got = motion::classify_window(&win);
            let full = motion::classify_features(&motion::features(&win));
            assert_eq!(
                got, full,
                "{path} at {end}: the cheap path decides as the full one"
            );
            let (a, b) = ((end - w) * k, ((end - 1) * k + 1).min(clip.frames()));
            out.push(Row {
                family: family.clone(),
                clip: path.to_string(),
                label,
                hz: (1.0 / s.frame_time).round() as u32,
                start_s: (end - w) as f32 * s.frame_time,
                truth: truth(label, &flight[a..b], &speed[a..b], leg),
                got,
                features,
            });
            end += hop;
        }
    }
    out
}

/// Right / total, per family and type, as a table.
pub struct Table {
    pub right: usize,
    pub total: usize,
    pub per_type: [(usize, usize); 3],
    pub per_family: BTreeMap<String, [(usize, usize); 3]>,
}

/// Prints the per-family / per-type table and the confusion matrix of `got`, returns counts.
pub fn report(rows: &[Row], got: impl Fn(&Row) -> MotionType) -> Table {
    let mut t = Table {
        right: 0,
        total: 0,
        per_type: [(0, 0); 3],
        per_family: BTreeMap::new(),
    };
    let mut confusion = [[0usize; 3]; 3];
    for r in rows {
        let (i, ok) = (r.truth.index(), (got(r) == r.truth) as usize);
        confusion[i][got(r).index()] += 1;
        t.right += ok;
        t.total += 1;
        t.per_type[i].0 += ok;
        t.per_type[i].1 += 1;
        let e = t.per_family.entry(r.family.clone()).or_insert([(0, 0); 3]);
        e[i].0 += ok;
        e[i].1 += 1;
    }
    let cell = |(r, n): (usize, usize)| {
        if n == 0 {
            "      -      ".to_string()
        } else {
            format!("{r:4}/{n:4} {:3.0}%", 100.0 * r as f32 / n as f32)
        }
    };
    eprintln!(
        "{:14} {:>13} {:>13} {:>13}",
        "family", "walk", "run", "jump"
    );
    for (f, c) in t
        .per_family
        .iter()
        .chain([(&"all".to_string(), &t.per_type)])
    {
        eprintln!("{f:14} {} {} {}", cell(c[0]), cell(c[1]), cell(c[2]));
    }
    eprintln!("truth \\ got   walk   run  jump");
    for ty in MotionType::ALL {
        let c = confusion[ty.index()];
        eprintln!("{:12} {:5} {:5} {:5}", ty.as_str(), c[0], c[1], c[2]);
    }
    t
}

/// Writes every row as CSV to the file named by `RECOIL_ONLINE_DUMP`, when set.
pub fn dump(rows: &[Row]) {
    let Ok(path) = std::env::var("RECOIL_ONLINE_DUMP") else {
        return;
    };
    let mut s = String::from(
        "family,clip,label,hz,start,truth,got,rise,bob,speed,froude,flight,ds,longest,flights,arm,accel\n",
    );
    for r in rows {
        let f = &r.features;
        s += &format!(
            "{},{},{},{},{:.2},{},{},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{},{:.1},{:.2}\n",
            r.family,
            r.clip,
            r.label.as_str(),
            r.hz,
            r.start_s,
            r.truth.as_str(),
            r.got.as_str(),
            f.root_rise,
            f.root_bob,
            f.speed,
            f.froude,
            f.flight,
            f.double_support,
            f.longest_flight_s,
            f.flights,
            f.arm_swing_deg,
            f.flight_accel
        );
    }
    std::fs::write(path, s).unwrap();
}
