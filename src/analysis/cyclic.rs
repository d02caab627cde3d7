//! The gait's own prediction of a frame's acceleration: walking and running repeat themselves
//! every stride, and every step with left and right swapped. A push is what the neighbouring
//! cycles do not show.
//!
//! The stride period comes from the feet (each foot lifts once per stride, so the heights'
//! autocorrelation peaks at the stride and not at the step). The residual of a frame is the
//! smallest horizontal distance between its acceleration (heading frame) and the same phase in
//! the cycles around it: one and two strides away as they are, a half and one and a half
//! strides away mirrored (lateral component negated), each searched over a small time shift
//! (strides vary in length by a few percent). The smallest over several copies keeps a single
//! perturbed copy (the push seen from a neighbouring cycle, the reaction after it) from
//! raising the residual of a clean frame.

use glam::Vec3;

/// Least normalised autocorrelation of the foot heights at the stride period for a motion to
/// count as cyclic. Clean walks and runs of the shared captures reach 0.7–0.95; standing
/// between single jumps does not.
pub const MIN_CORRELATION: f32 = 0.5;

/// Copies of a frame compared with it: (offset in strides, mirrored).
const COPIES: [(f32, bool); 8] = [
    (-0.5, true),
    (0.5, true),
    (-1.0, false),
    (1.0, false),
    (-1.5, true),
    (1.5, true),
    (-2.0, false),
    (2.0, false),
];

/// Stride period (s): the lag in `lags` (s) of the highest normalised autocorrelation of the
/// feet's heights (each foot's mean removed, summed over feet), or `None` when it stays under
/// [`MIN_CORRELATION`] or the series is shorter than twice the shortest lag.
pub fn stride_period(feet: &[Vec<f32>], dt: f32, lags: (f32, f32)) -> Option<f32> {
    let n = feet.first()?.len();
    let lo = ((lags.0 / dt).round() as usize).max(1);
    let hi = ((lags.1 / dt).round() as usize).min(n / 2);
    if lo >= hi {
        return None;
    }
    let centred: Vec<Vec<f32>> = feet
        .iter()
        .map(|h| {
            let m = h.iter().sum::<f32>() / h.len().max(1) as f32;
            h.iter().map(|y| y - m).collect()
        })
        .collect();
    let corr = |lag: usize| {
        let (mut xy, mut xx, mut yy) = (0.0f64, 0.0f64, 0.0f64);
        for h in &centred {
            for t in 0..n - lag {
                let (a, b) = (h[t] as f64, h[t + lag] as f64);
                xy += a * b;
                xx += a * a;
                yy += b * b;
            }
        }
        (xy / (xx * yy).sqrt().max(1e-12)) as f32
    };
    let r: Vec<f32> = (lo..=hi).map(corr).collect();
    // The first local maximum that reaches the floor (a later one is a multiple of it).
    (1..r.len().saturating_sub(1))
        .find(|&i| r[i] >= r[i - 1] && r[i] >= r[i + 1] && r[i] >= MIN_CORRELATION)
        .map(|i| (lo + i) as f32 * dt)
}

/// Stride period per frame (s): [`stride_period`] over stretches of `span` seconds centred
/// every half second (the whole series when it is shorter), each frame taking the nearest
/// stretch's. A run that changes speed or turns keeps a period where one figure for the whole
/// clip would correlate poorly.
pub fn local_periods(feet: &[Vec<f32>], dt: f32, lags: (f32, f32), span: f32) -> Vec<Option<f32>> {
    let n = feet.first().map_or(0, Vec::len);
    let len = ((span / dt).round() as usize).max(2);
    if n <= len {
        return vec![stride_period(feet, dt, lags); n];
    }
    let hop = ((0.5 / dt).round() as usize).max(1);
    let starts: Vec<usize> = (0..=(n - len)).step_by(hop).collect();
    let periods: Vec<Option<f32>> = starts
        .iter()
        .map(|&s| {
            let part: Vec<Vec<f32>> = feet.iter().map(|h| h[s..s + len].to_vec()).collect();
            stride_period(&part, dt, lags)
        })
        .collect();
    (0..n)
        .map(|t| {
            let k = (t.saturating_sub(len / 2) + hop / 2) / hop;
            periods[k.min(periods.len() - 1)]
        })
        .collect()
}

/// Cyclic residual per frame (see the module documentation). `accel` is the horizontal
/// acceleration in the heading frame (+X lateral), `periods` the stride (s) per frame (None: no
/// cycle there), `shift` the time shift searched either side of each copy as a share of the
/// stride; only frames in `valid` serve as copies. A frame with no period or no copy in range
/// keeps its own |a_xz| (nothing predicts it). `copies` takes the first of the copies in order
/// of distance (±½ stride mirrored, ±1, ±1½ mirrored, ±2; 2 to 8).
pub fn residual(
    accel: &[Vec3],
    dt: f32,
    periods: &[Option<f32>],
    (shift, copies): (f32, usize),
    valid: (usize, usize),
) -> Vec<f32> {
    let mirror = |v: Vec3| Vec3::new(-v.x, 0.0, v.z);
    let flat = |v: Vec3| Vec3::new(v.x, 0.0, v.z);
    (0..accel.len())
        .map(|t| {
            let a = flat(accel[t]);
            let mut best = f32::INFINITY;
            let Some(period) = periods[t] else {
                return a.length();
            };
            let s = (shift * period / dt).round() as i64;
            for &(k, mirrored) in &COPIES[..copies.min(COPIES.len())] {
                let centre = t as i64 + (k * period / dt).round() as i64;
                for c in centre - s..=centre + s {
                    if c < valid.0 as i64 || c >= valid.1 as i64 {
                        continue;
                    }
                    let b = flat(accel[c as usize]);
                    let b = if mirrored { mirror(b) } else { b };
                    best = best.min((a - b).length());
                }
            }
            if best.is_finite() { best } else { a.length() }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn period_of_two_feet_in_antiphase() {
        let dt = 0.01;
        let t = |i: usize| i as f32 * dt;
        let w = std::f32::consts::TAU / 1.1;
        let left: Vec<f32> = (0..600).map(|i| (w * t(i)).sin().max(0.0)).collect();
        let right: Vec<f32> = (0..600).map(|i| (-(w * t(i)).sin()).max(0.0)).collect();
        let p = stride_period(&[left, right], dt, (0.4, 2.0)).expect("periodic");
        assert!((p - 1.1).abs() < 0.02, "{p}");
        assert_eq!(stride_period(&[vec![0.0; 600]], dt, (0.4, 2.0)), None);
    }

    #[test]
    fn residual_removes_the_cycle_and_keeps_a_bump() {
        let dt = 0.01;
        let w = std::f32::consts::TAU / 1.0;
        let mut acc: Vec<Vec3> = (0..500)
            .map(|i| {
                let t = i as f32 * dt;
                Vec3::new((w * t).sin(), 0.0, (2.0 * w * t).cos())
            })
            .collect();
        for a in &mut acc[250..260] {
            a.z += 2.0;
        }
        let r = residual(&acc, dt, &[Some(1.0); 500], (0.02, 8), (0, 500));
        assert!(r[100] < 0.05 && r[400] < 0.05, "{} {}", r[100], r[400]);
        // The time-shift search lets a copy slide by up to 2 frames, which may take a little off.
        assert!(r[255] > 1.7, "{}", r[255]);
    }
}
