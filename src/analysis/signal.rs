//! Small signal helpers shared by the detectors: smoothing, derivatives and robust statistics.
//!
//! Everything takes plain slices sampled at a fixed frame time; widths are given in seconds so
//! 30 fps and 120 Hz clips behave alike.

use glam::Vec3;

/// Gaussian smoothing of a per-frame series, standard deviation `sigma` seconds (frame time
/// `dt`). The kernel is truncated at 3σ and renormalised at the ends, so a constant stays
/// constant and the ends are not pulled towards zero. `sigma` below half a frame returns a copy.
pub fn smooth(values: &[Vec3], dt: f32, sigma: f32) -> Vec<Vec3> {
    let s = sigma / dt;
    if !(s.is_finite() && s >= 0.5) || values.len() < 2 {
        return values.to_vec();
    }
    let half = (3.0 * s).ceil() as isize;
    let kernel: Vec<f32> = (-half..=half)
        .map(|k| (-(k as f32).powi(2) / (2.0 * s * s)).exp())
        .collect();
    let n = values.len() as isize;
    (0..n)
        .map(|i| {
            let (mut acc, mut w) = (Vec3::ZERO, 0.0);
            for (k, &g) in (-half..=half).zip(&kernel) {
                let j = i + k;
                if (0..n).contains(&j) {
                    acc += values[j as usize] * g;
                    w += g;
                }
            }
            acc / w
        })
        .collect()
}

/// Central-difference derivative of a single series (one-sided at the ends), units per second.
pub fn derivative(values: &[Vec3], dt: f32) -> Vec<Vec3> {
    crate::mocap::kinematics::differentiate(values, 1, dt)
}

/// The `q`-quantile (0..=1) of a set of numbers (nearest rank): the value a sorted copy holds
/// at that rank, found by selection on a copy (linear time; the same value a full sort gives,
/// the order being total). NaNs sort last; an empty slice gives NaN.
pub fn quantile(values: &[f32], q: f32) -> f32 {
    if values.is_empty() {
        return f32::NAN;
    }
    let mut v = values.to_vec();
    let i = ((v.len() - 1) as f32 * q.clamp(0.0, 1.0)).round() as usize;
    *v.select_nth_unstable_by(i, f32::total_cmp).1
}

/// Median of a set of numbers.
pub fn median(values: &[f32]) -> f32 {
    quantile(values, 0.5)
}

/// Median and the median absolute deviation scaled to a normal standard deviation
/// (1.4826 · MAD), the robust centre and spread of a series.
pub fn median_mad(values: &[f32]) -> (f32, f32) {
    let m = median(values);
    let dev: Vec<f32> = values.iter().map(|v| (v - m).abs()).collect();
    (m, 1.4826 * median(&dev))
}

/// The mean of `x` over the `m` frames starting at each frame (fewer at the end).
pub fn forward_mean(x: &[Vec3], m: usize) -> Vec<Vec3> {
    let mut prefix = Vec::with_capacity(x.len() + 1);
    prefix.push(Vec3::ZERO);
    for v in x {
        prefix.push(*prefix.last().unwrap() + *v);
    }
    (0..x.len())
        .map(|t| {
            let end = (t + m).min(x.len());
            (prefix[end] - prefix[t]) / (end - t) as f32
        })
        .collect()
}

/// Horizontal (XZ) part of a vector.
pub fn horizontal(v: Vec3) -> Vec3 {
    Vec3::new(v.x, 0.0, v.z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smoothing_keeps_constants_and_lines() {
        let c = vec![Vec3::splat(2.0); 50];
        assert!(
            smooth(&c, 0.01, 0.05)
                .iter()
                .all(|v| (*v - c[0]).length() < 1e-5)
        );
        let line: Vec<Vec3> = (0..50).map(|i| Vec3::X * i as f32).collect();
        let s = smooth(&line, 0.01, 0.05);
        // Away from the ends a symmetric kernel leaves a line unchanged.
        assert!((s[25] - line[25]).length() < 1e-3, "{:?}", s[25]);
    }

    #[test]
    fn robust_statistics() {
        let v = [1.0, 2.0, 3.0, 4.0, 100.0];
        let (m, s) = median_mad(&v);
        assert_eq!(m, 3.0);
        assert!((s - 1.4826).abs() < 1e-4, "{s}");
        assert_eq!(quantile(&v, 1.0), 100.0);
        assert!(quantile(&[], 0.5).is_nan());
        // Selection gives what a sorted copy holds at every rank, ties and NaN included.
        let mut x = 987u32;
        let w: Vec<f32> = (0..101)
            .map(|k| {
                x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                if k == 7 {
                    f32::NAN
                } else {
                    ((x >> 20) % 17) as f32 - 8.0
                }
            })
            .collect();
        let mut sorted = w.clone();
        sorted.sort_by(f32::total_cmp);
        for k in 0..=20 {
            let q = k as f32 / 20.0;
            let i = ((w.len() - 1) as f32 * q).round() as usize;
            assert_eq!(quantile(&w, q).to_bits(), sorted[i].to_bits(), "q {q}");
        }
    }

    #[test]
    fn the_forward_mean_of_a_box_peaks_where_the_box_starts() {
        // A 0.1 s constant push at 120 Hz (12 frames from frame 40) on a quiet series: the
        // 12-frame mean reaches the push's own level only over exactly its span.
        let x: Vec<Vec3> = (0..100)
            .map(|i| Vec3::X * if (40..52).contains(&i) { 3.0 } else { 0.0 })
            .collect();
        let m = forward_mean(&x, 12);
        let best = (0..m.len())
            .max_by(|&a, &b| m[a].x.total_cmp(&m[b].x))
            .unwrap();
        assert_eq!(best, 40);
        assert!((m[40].x - 3.0).abs() < 1e-5 && (m[34].x - 1.5).abs() < 1e-5);
        // The tail averages what is left.
        assert!((m[99].x).abs() < 1e-6 && m.len() == 100);
    }
}
