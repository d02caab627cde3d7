//! The reactions of a run (`outcomes.md`): outcome counts and peak COM deviation from the
//! capture, per strength level and per motion type.

use crate::labels::{MotionType, Outcome, Strength};
use crate::mocap::Clip;
use crate::physics::body::BodyModel;
use crate::physics::sim::{SimResult, metrics};

/// One simulated push as the summary sees it.
#[derive(Clone, Copy, Debug)]
pub struct Reaction {
    pub motion: MotionType,
    pub strength: Strength,
    pub outcome: Option<Outcome>,
    /// Largest horizontal distance (m) of the simulated COM from the captured COM after the
    /// push.
    pub peak_deviation: f32,
    /// Recovery steps taken.
    pub recovery_steps: usize,
}

impl Reaction {
    /// Measures a result against its capture window.
    pub fn of(
        motion: MotionType,
        strength: Strength,
        r: &SimResult,
        capture: &Clip,
        body: &BodyModel,
    ) -> Reaction {
        let cap = metrics::com_path(capture, body);
        Reaction {
            motion,
            strength,
            outcome: r.outcome,
            peak_deviation: metrics::peak_horizontal_deviation(
                &r.com,
                &cap,
                r.push_frame_in_window,
            ),
            recovery_steps: r.footsteps.iter().filter(|s| s.recovery).count(),
        }
    }
}

/// Median, 10th and 90th percentile of a sample (0 when empty).
fn quantiles(mut v: Vec<f32>) -> [f32; 3] {
    if v.is_empty() {
        return [0.0; 3];
    }
    v.sort_by(f32::total_cmp);
    let q = |p: f32| v[((v.len() - 1) as f32 * p).round() as usize];
    [q(0.1), q(0.5), q(0.9)]
}

/// One table row: count, outcomes, peak deviation quantiles (cm), mean recovery steps.
fn row(label: &str, sel: &[&Reaction]) -> String {
    let count = |o: Option<Outcome>| sel.iter().filter(|r| r.outcome == o).count();
    let [p10, p50, p90] = quantiles(sel.iter().map(|r| r.peak_deviation * 100.0).collect());
    let steps = sel.iter().map(|r| r.recovery_steps).sum::<usize>() as f32;
    format!(
        "| {label} | {} | {} | {} | {} | {} | {} | {p10:.0} | {p50:.0} | {p90:.0} | {:.1} |\n",
        sel.len(),
        count(Some(Outcome::Sway)),
        count(Some(Outcome::Step)),
        count(Some(Outcome::Stumble)),
        count(Some(Outcome::Fall)),
        count(None),
        steps / sel.len().max(1) as f32,
    )
}

/// The Markdown report: per strength over every motion type, then per motion type × strength.
pub fn to_markdown(reactions: &[Reaction]) -> String {
    let mut out = String::from(
        "Outcome of every simulated push and the peak horizontal distance of the simulated COM \
         from the captured COM after the push (cm; p10 / median / p90).\n\n\
         | pushes | n | sway | step | stumble | fall | unlabelled | peak p10 | peak median | \
         peak p90 | recovery steps |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for s in Strength::ALL {
        let sel: Vec<&Reaction> = reactions.iter().filter(|r| r.strength == *s).collect();
        out += &row(&format!("strength {s}"), &sel);
    }
    for m in MotionType::ALL {
        for s in Strength::ALL {
            let sel: Vec<&Reaction> = reactions
                .iter()
                .filter(|r| r.motion == *m && r.strength == *s)
                .collect();
            if !sel.is_empty() {
                out += &row(&format!("{m} {s}"), &sel);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_and_quantiles() {
        let r = |strength, outcome, d| Reaction {
            motion: MotionType::Walk,
            strength,
            outcome,
            peak_deviation: d,
            recovery_steps: 1,
        };
        let all = [
            r(Strength::C, Some(Outcome::Fall), 0.5),
            r(Strength::C, Some(Outcome::Step), 0.3),
            r(Strength::A, Some(Outcome::Sway), 0.02),
        ];
        let md = to_markdown(&all);
        assert!(
            md.contains("| strength c | 2 | 0 | 1 | 0 | 1 | 0 | 30 | 50 | 50 | 1.0 |"),
            "{md}"
        );
        assert!(
            md.contains("| strength a | 1 | 1 | 0 | 0 | 0 | 0 | 2 | 2 | 2 | 1.0 |"),
            "{md}"
        );
        assert!(!md.contains("run"));
    }
}
