//! Physics on the CMU jumps: in flight the centre of mass follows a parabola with g ≈ 9.8 m/s²
//! and the angular momentum about it stays nearly constant. This checks units (cm, CMU ASF
//! units), frame rates (16_01/16_02 must be read at 120 Hz, not the 30 fps their header says)
//! and the body model's masses together.

#[path = "foundation_common.rs"]
mod common;

use glam::Vec3;
use recoil::analysis::signal::smooth;
use recoil::mocap::Clip;
use recoil::mocap::kinematics::{GlobalPoses, forward_kinematics};
use recoil::mocap::names::{self, Role};
use recoil::physics::{body::BodyModel, momentum};

/// Height (m) above the clip's floor the lowest foot point must clear to count as flight.
const FLIGHT_CLEARANCE: f32 = 0.05;
/// Seconds cut from each end of the flight (take-off and touch-down blur the contact).
const FLIGHT_TRIM: f32 = 0.03;
/// Smoothing (s) of the angular momentum before its wobble is measured: a 120 Hz capture's
/// root orientation jitters by ~1° per frame, which the derivative turns into ±8 kg·m²/s.
const L_SMOOTHING: f32 = 0.025;

/// Lowest point of the feet per frame: foot and toe joints and their End Sites (CMU Daz-style
/// feet have no toe joint; the End Site is the toe tip).
fn lowest_foot_point(clip: &Clip, p: &GlobalPoses) -> Vec<f32> {
    let roles = names::roles(&clip.skeleton);
    let feet: Vec<usize> = (0..clip.joints())
        .filter(|&j| matches!(roles[j].0, Role::Foot | Role::Toe))
        .collect();
    (0..p.frames())
        .map(|f| {
            let mut low = f32::MAX;
            for &j in &feet {
                low = low.min(p.position(f, j).y);
                for (_, o) in clip.skeleton.end_sites.iter().filter(|(k, _)| *k == j) {
                    low = low.min((p.position(f, j) + p.orientation(f, j) * *o).y);
                }
            }
            low
        })
        .collect()
}

/// The longest run of frames with the feet clear of the floor, trimmed.
fn flight(clip: &Clip, p: &GlobalPoses) -> (usize, usize) {
    let low = lowest_foot_point(clip, p);
    let floor = recoil::analysis::signal::quantile(&low, 0.05);
    let (mut best, mut start, mut run) = ((0, 0), 0, 0);
    for (f, &l) in low.iter().enumerate() {
        if l > floor + FLIGHT_CLEARANCE {
            if run == 0 {
                start = f;
            }
            run += 1;
            if run > best.1 - best.0 {
                best = (start, f + 1);
            }
        } else {
            run = 0;
        }
    }
    let trim = (FLIGHT_TRIM / clip.frame_time).round() as usize;
    (best.0 + trim, best.1.saturating_sub(trim))
}

/// Least-squares polynomial fit of degree 1 or 2: coefficients [c0, c1, (c2)].
#[allow(clippy::needless_range_loop)]
fn polyfit(t: &[f64], y: &[f64], degree: usize) -> Vec<f64> {
    let k = degree + 1;
    let mut m = vec![vec![0.0; k]; k];
    let mut r = vec![0.0; k];
    for (&ti, &yi) in t.iter().zip(y) {
        let p: Vec<f64> = (0..k).map(|i| ti.powi(i as i32)).collect();
        for i in 0..k {
            r[i] += p[i] * yi;
            for j in 0..k {
                m[i][j] += p[i] * p[j];
            }
        }
    }
    for i in 0..k {
        for row in i + 1..k {
            let f = m[row][i] / m[i][i];
            for j in 0..k {
                m[row][j] -= f * m[i][j];
            }
            r[row] -= f * r[i];
        }
    }
    let mut x = vec![0.0; k];
    for i in (0..k).rev() {
        x[i] = (r[i] - (i + 1..k).map(|j| m[i][j] * x[j]).sum::<f64>()) / m[i][i];
    }
    x
}

struct Figures {
    flight_s: f32,
    g: f64,
    fit_rms_mm: f64,
    l_mean: Vec3,
    /// |linear trend| × flight time (kg·m²/s): how far L drifts over the flight.
    l_drift: f32,
    /// Largest deviation of the smoothed L from its flight mean (kg·m²/s).
    l_wobble: f32,
    /// Largest |L| of the smoothed series over the whole clip (kg·m²/s), for scale.
    l_peak: f32,
}

fn figures(clip: &Clip) -> Figures {
    let p = forward_kinematics(clip);
    let body = BodyModel::default_for(&clip.skeleton);
    let dt = clip.frame_time;
    let wb = momentum::whole_body(&body, &p, dt);
    let (a, b) = flight(clip, &p);
    assert!(b > a + 10, "no flight phase found: [{a}, {b})");
    let t: Vec<f64> = (a..b).map(|f| f as f64 * dt as f64).collect();
    let y: Vec<f64> = (a..b).map(|f| wb.com[f].y as f64).collect();
    let q = polyfit(&t, &y, 2);
    let rms = (t
        .iter()
        .zip(&y)
        .map(|(ti, yi)| (yi - q[0] - q[1] * ti - q[2] * ti * ti).powi(2))
        .sum::<f64>()
        / t.len() as f64)
        .sqrt();
    let l = smooth(&wb.angular_momentum, dt, L_SMOOTHING);
    let flight_l = &l[a..b];
    let l_mean = flight_l.iter().copied().sum::<Vec3>() / flight_l.len() as f32;
    let duration = (b - a) as f32 * dt;
    let slope = Vec3::from_array(std::array::from_fn(|axis| {
        let v: Vec<f64> = flight_l.iter().map(|x| x[axis] as f64).collect();
        polyfit(&t, &v, 1)[1] as f32
    }));
    Figures {
        flight_s: duration,
        g: -2.0 * q[2],
        fit_rms_mm: rms * 1000.0,
        l_mean,
        l_drift: slope.length() * duration,
        l_wobble: flight_l
            .iter()
            .map(|x| (*x - l_mean).length())
            .fold(0.0, f32::max),
        l_peak: l.iter().map(|x| x.length()).fold(0.0, f32::max),
    }
}

#[test]
fn cmu_jump_flight_is_ballistic() {
    let m = common::manifest();
    let mut gs = Vec::new();
    eprintln!("clip                flight   g(m/s²)  fit rms   |L̄|   L drift  L wobble  peak |L|");
    for e in m.clips.iter().filter(|e| e.path.starts_with("cmu/jump")) {
        let clip = common::load(&m, &e.path.to_string_lossy());
        let f = figures(&clip);
        eprintln!(
            "{:18} {:6.3} s {:8.2} {:6.2} mm {:6.2} {:8.2} {:9.2} {:9.2}",
            e.path.display(),
            f.flight_s,
            f.g,
            f.fit_rms_mm,
            f.l_mean.length(),
            f.l_drift,
            f.l_wobble,
            f.l_peak
        );
        let name = e.path.display();
        assert!((8.5..11.0).contains(&f.g), "{name}: g = {:.2}", f.g);
        assert!(
            f.fit_rms_mm < 5.0,
            "{name}: COM off its parabola by {:.2} mm rms",
            f.fit_rms_mm
        );
        assert!(
            f.l_drift < 3.0,
            "{name}: L drifts by {:.2} kg·m²/s in flight",
            f.l_drift
        );
        assert!(
            f.l_wobble < 5.0,
            "{name}: L wobbles by {:.2} kg·m²/s in flight",
            f.l_wobble
        );
        gs.push(f.g);
    }
    let mean = gs.iter().sum::<f64>() / gs.len() as f64;
    eprintln!("mean g over {} jumps: {mean:.2} m/s²", gs.len());
    assert!((mean - 9.81).abs() < 0.6, "mean g {mean:.2}");
}

#[test]
fn the_16_xx_jumps_read_at_their_header_rate_are_not_physical() {
    // The same check fails by a factor 16 when 16_01 is read at the 30 fps its header says.
    let m = common::manifest();
    let e = m
        .clips
        .iter()
        .find(|e| e.path.ends_with("16_01.bvh"))
        .unwrap();
    let mut clip = recoil::mocap::bvh::read_file(m.resolve(e)).unwrap();
    let mut opts = m.load_options(e);
    opts.fps = None;
    clip.apply(&opts);
    let g = figures(&clip).g;
    assert!(g < 1.5, "g = {g:.2} at 30 fps");
}
