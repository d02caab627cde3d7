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
    /// Longest run of consecutive frames with no foot down (s).
    pub longest_flight_s: f32,
    /// Number of separate flight phases.
    pub flights: usize,
    /// Share of frames with both feet down.
    pub double_support: f32,
}

/// Contacts of a window from the lowest point of each foot per frame (`[left, right]`, m),
/// frame time `dt` (s) and leg length `leg` (m). Missing or mismatched feet give zeros.
pub fn contacts(feet: &[Vec<f32>; 2], dt: f32, leg: f32) -> Contacts {
    let (l, r) = (&feet[0], &feet[1]);
    if l.is_empty() || l.len() != r.len() {
        return Contacts::default();
    }
    let lower: Vec<f32> = l.iter().zip(r).map(|(a, b)| a.min(*b)).collect();
    let floor = quantile(&lower, FLOOR_QUANTILE);
    let up = floor + CONTACT_SHARE * leg;
    let (mut flying, mut both, mut run, mut longest, mut flights) = (0, 0, 0usize, 0usize, 0);
    for (a, b) in l.iter().zip(r) {
        if *a > up && *b > up {
            flying += 1;
            run += 1;
            if run == 1 {
                flights += 1;
            }
            longest = longest.max(run);
        } else {
            run = 0;
            both += (*a <= up && *b <= up) as usize;
        }
    }
    let n = l.len() as f32;
    Contacts {
        flight: flying as f32 / n,
        longest_flight_s: longest as f32 * dt,
        flights,
        double_support: both as f32 / n,
    }
}
