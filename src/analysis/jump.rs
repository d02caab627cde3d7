//! Sudden changes of acceleration: a push switches a force on within a frame, while gait's own
//! forces rise and fall over tens of milliseconds. The jump at a frame is the difference of
//! two straight-line extrapolations of the acceleration to that frame, one from the frames just
//! after it and one from the frames just before it; a smooth acceleration (any constant jerk)
//! extrapolates to the same value from both sides, a step does not.

use glam::Vec3;

/// Acceleration jump per frame (vector, same frame as `accel`): the extrapolation from the
/// `w` frames after the frame minus that from the `w` frames before it (`w` ≥ 2; zero where a
/// side does not fit in the series).
pub fn jumps(accel: &[Vec3], w: usize) -> Vec<Vec3> {
    let w = w.max(2);
    let n = accel.len();
    // Least-squares line through points at offsets x (frames) extrapolated to offset 0.
    let extrapolate = |xs: &mut dyn Iterator<Item = (f32, Vec3)>| {
        let pts: Vec<(f32, Vec3)> = xs.collect();
        let k = pts.len() as f32;
        let mx = pts.iter().map(|p| p.0).sum::<f32>() / k;
        let my = pts.iter().map(|p| p.1).sum::<Vec3>() / k;
        let sxx: f32 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
        let sxy: Vec3 = pts.iter().map(|p| (p.1 - my) * (p.0 - mx)).sum();
        my + sxy / sxx.max(1e-9) * (0.0 - mx)
    };
    (0..n)
        .map(|t| {
            if t < w || t + w >= n {
                return Vec3::ZERO;
            }
            let left = extrapolate(&mut (1..=w).map(|d| (-(d as f32), accel[t - d])));
            let right = extrapolate(&mut (1..=w).map(|d| (d as f32, accel[t + d])));
            right - left
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_jumps_and_a_ramp_does_not() {
        let ramp: Vec<Vec3> = (0..40).map(|i| Vec3::X * (0.3 * i as f32)).collect();
        assert!(jumps(&ramp, 4).iter().all(|j| j.length() < 1e-4));
        let step: Vec<Vec3> = (0..40)
            .map(|i| Vec3::Z * if i >= 20 { 2.0 } else { 0.0 })
            .collect();
        let j = jumps(&step, 4);
        assert!((j[20].z - 2.0).abs() < 0.6, "{:?}", j[20]);
        assert!(j[10].length() < 1e-6 && j[30].length() < 1e-6);
    }
}
