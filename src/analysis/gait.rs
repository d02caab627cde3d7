//! Foot-contact features of a short window of poses: flight phases (no foot on the ground) and
//! double support (both feet down), from the lowest point of each foot per frame.
//!
//! The floor is estimated per window, so a floor that drifts over a long take (a few cm over a
//! minute) does not matter over 1–2 s: it is the low quantile [`FLOOR_QUANTILE`] of the lower
//! foot's height over the window. A foot is down when its lowest point is within
//! [`CONTACT_SHARE`] of the leg length of that floor.

use super::signal::quantile;

/// A foot is down when its lowest point is within this share of the leg length of the floor
/// (~5 cm on an adult, ~3 cm on a child): a foot in swing clears the floor by 1–2 cm at
/// mid-swing only for an instant, and by more than 10 cm most of the swing.
pub const CONTACT_SHARE: f32 = 0.06;
/// Quantile of the lower foot's height that is the window's floor: low, so that flight frames
/// (at most ~0.65 s of a 1 s window) do not raise it, not the minimum, so that one frame's
/// marker glitch does not lower it.
pub const FLOOR_QUANTILE: f32 = 0.02;

/// Foot-contact features of one window.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Contacts {
    /// Share of frames with no foot down.
    pub flight: f32,
    /// Longest ballistic flight phase (s): consecutive frames with no foot down in which the
    /// pelvis falls freely.
    pub longest_flight_s: f32,
    /// Number of separate ballistic flight phases.
    pub flights: usize,
    /// Share of frames with both feet down.
    pub double_support: f32,
    /// Pelvis vertical acceleration (m/s²) over the longest ballistic flight phase (0 if none).
    pub flight_accel: f32,
}

/// Contacts of a window from the lowest point of each foot per frame (`[left, right]`, m), the
/// pelvis height per frame (m), frame time `dt` (s) and leg length `leg` (m). Only ballistic
/// flight phases count in [`Contacts::longest_flight_s`] and [`Contacts::flights`] (see
/// [`ballistic`]). Missing or mismatched feet give zeros.
pub fn contacts(feet: &[Vec<f32>; 2], pelvis_y: &[f32], dt: f32, leg: f32) -> Contacts {
    let (l, r) = (&feet[0], &feet[1]);
    if l.is_empty() || l.len() != r.len() || pelvis_y.len() != l.len() {
        return Contacts::default();
    }
    let lower: Vec<f32> = l.iter().zip(r).map(|(a, b)| a.min(*b)).collect();
    let floor = quantile(&lower, FLOOR_QUANTILE);
    let up = floor + CONTACT_SHARE * leg;
    let flying: Vec<bool> = lower.iter().map(|&h| h > up).collect();
    let both = l
        .iter()
        .zip(r)
        .filter(|(a, b)| **a <= up && **b <= up)
        .count();
    let mut out = Contacts {
        flight: flying.iter().filter(|&&x| x).count() as f32 / l.len() as f32,
        double_support: both as f32 / l.len() as f32,
        ..Contacts::default()
    };
    let mut f = 0;
    while f < flying.len() {
        if !flying[f] {
            f += 1;
            continue;
        }
        let e = (f..flying.len())
            .find(|&k| !flying[k])
            .unwrap_or(flying.len());
        let accel = vertical_acceleration(pelvis_y, f, e, dt);
        if ballistic(accel) {
            out.flights += 1;
            if (e - f) as f32 * dt > out.longest_flight_s {
                out.longest_flight_s = (e - f) as f32 * dt;
                out.flight_accel = accel;
            }
        }
        f = e;
    }
    out
}

/// Whether a flight phase whose pelvis had vertical acceleration `accel` (m/s²) was one: in
/// flight nothing but gravity acts on the body, so its centre of mass falls at g. The pelvis
/// follows the centre of mass to within the legs' swing; more than half of g downwards is taken
/// as free fall. Stepping onto a raised surface (both feet above the window's floor, the body
/// held up) has ~0.
pub fn ballistic(accel: f32) -> bool {
    accel < -0.5 * super::support::G
}

/// Vertical acceleration (m/s², the second derivative of a least-squares parabola) of the
/// pelvis over frames `a..b` and one frame either side (take-off and landing); NaN with fewer
/// than three frames.
fn vertical_acceleration(y: &[f32], a: usize, b: usize, dt: f32) -> f32 {
    let (s, e) = (a.saturating_sub(1), (b + 1).min(y.len()));
    let n = e - s;
    if n < 3 {
        return f32::NAN;
    }
    // Centred time keeps the normal equations well conditioned.
    let mid = 0.5 * (n - 1) as f64;
    let (mut m, mut v) = ([[0.0f64; 3]; 3], [0.0f64; 3]);
    for (i, &yi) in y[s..e].iter().enumerate() {
        let t = (i as f64 - mid) * dt as f64;
        let basis = [1.0, t, t * t];
        for r in 0..3 {
            for c in 0..3 {
                m[r][c] += basis[r] * basis[c];
            }
            v[r] += basis[r] * yi as f64;
        }
    }
    (2.0 * solve3(m, v)[2]) as f32
}

/// Solves the 3×3 system `m x = v` by Cramer's rule (NaN when singular).
fn solve3(m: [[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&m);
    std::array::from_fn(|k| {
        let mut mk = m;
        for r in 0..3 {
            mk[r][k] = v[r];
        }
        det(&mk) / d
    })
}
