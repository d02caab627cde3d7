//! Streamed-window evaluation of the online motion type (see tests/analysis_online.rs for the
//! ground-truth rule).

use std::collections::BTreeMap;

use recoil::analysis::motion::{self, MotionFeatures, WindowTruth};
use recoil::labels::MotionType;
use recoil::mocap::Clip;
use recoil::mocap::manifest::Manifest;

/// Streamed window length (s).
pub const WINDOW_S: f32 = 1.0;
/// Time between classified windows (s).
pub const HOP_S: f32 = 0.25;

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

/// Classifies the streamed windows of a clip at its own rate and at 30 Hz.
pub fn evaluate(path: &str, label: MotionType, clip: &Clip) -> Vec<Row> {
    let reference = WindowTruth::of(clip);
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
                truth: reference.motion(label, a, b),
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
