//! The evaluation table as Markdown.

use std::fmt::Write as _;

use super::{EvalReport, Method, Outcome, Reference};

fn mean(v: &[f32]) -> f32 {
    if v.is_empty() {
        f32::NAN
    } else {
        v.iter().sum::<f32>() / v.len() as f32
    }
}

fn percentile(v: &[f32], p: f32) -> f32 {
    if v.is_empty() {
        return f32::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f32::total_cmp);
    s[((s.len() - 1) as f32 * p).round() as usize]
}

/// Per-method aggregates, in [`Method::ALL`] order.
pub fn rows(report: &EvalReport) -> Vec<(Method, Vec<&Outcome>)> {
    Method::ALL
        .iter()
        .map(|&m| {
            (
                m,
                report.outcomes.iter().filter(|o| o.method == m).collect(),
            )
        })
        .collect()
}

/// Mean MPJPE (cm) of a method, for tests and summaries.
pub fn mean_mpjpe(report: &EvalReport, method: Method) -> f32 {
    let v: Vec<f32> = report
        .outcomes
        .iter()
        .filter(|o| o.method == method)
        .map(|o| o.mpjpe_cm)
        .collect();
    mean(&v)
}

/// Percentage of `true` (with the count), or "–" when nothing was judged.
fn share(v: &[bool]) -> String {
    if v.is_empty() {
        return "–".into();
    }
    let n = v.iter().filter(|&&b| b).count();
    format!("{:.0} ({n}/{})", 100.0 * n as f32 / v.len() as f32, v.len())
}

/// Ours and ours pooled over every skeleton kind, per kind of the query.
fn kind_table(s: &mut String, report: &EvalReport) {
    let _ = writeln!(
        s,
        "\nPer skeleton kind of the query: ours against ours with every kind pooled (\"other kind %\": pooled retrievals drawn from another kind than the query's).\n"
    );
    let _ = writeln!(
        s,
        "| kind (a clip of it) | joints | events | queries | MPJPE cm ours / pooled | root cm ours / pooled | with force % ours / pooled | same outcome % ours / pooled | other kind % |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for k in &report.kinds {
        let of = |m: Method| -> Vec<&Outcome> {
            report
                .outcomes
                .iter()
                .filter(|o| o.method == m && o.kind == k.topology)
                .collect()
        };
        let (ours, pooled) = (of(Method::Ours), of(Method::OursPooled));
        let m = |os: &[&Outcome], g: fn(&Outcome) -> f32| {
            mean(&os.iter().map(|o| g(o)).collect::<Vec<f32>>())
        };
        let b = |os: &[&Outcome], g: fn(&Outcome) -> Option<bool>| {
            share(&os.iter().filter_map(|o| g(o)).collect::<Vec<bool>>())
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.2} / {:.2} | {:.1} / {:.1} | {} / {} | {} / {} | {} |",
            k.example,
            k.joints,
            k.events,
            ours.len(),
            m(&ours, |o| o.mpjpe_cm),
            m(&pooled, |o| o.mpjpe_cm),
            m(&ours, |o| o.root_cm),
            m(&pooled, |o| o.root_cm),
            b(&ours, |o| o.with_force),
            b(&pooled, |o| o.with_force),
            b(&ours, |o| o.same_outcome),
            b(&pooled, |o| o.same_outcome),
            b(&pooled, |o| o.other_kind),
        );
    }
}

/// MPJPE per motion type and ground-truth outcome of the query: how far the truth is from no
/// reaction at all, what the reaction adds when the future is known (layered on the played
/// clip), and the streamed figures, with how far the streamed body faces from the truth.
fn outcome_table(s: &mut String, report: &EvalReport) {
    use crate::labels::{MotionType, Outcome as O};
    let of: std::collections::HashMap<i64, (MotionType, O)> = report
        .references
        .iter()
        .filter_map(|r| Some((r.query, (r.label, r.outcome?))))
        .collect();
    if of.is_empty() {
        return;
    }
    let methods = [
        Method::NoReaction,
        Method::OursLayeredPlayhead,
        Method::PoseNearest,
        Method::Ours,
        Method::OursIntendedPath,
    ];
    let _ = writeln!(
        s,
        "\nMPJPE (cm) by the query's motion type and its ground truth's outcome: no reaction, ours layered on the played clip (the future known, where the query's base capture is in the database), pose nearest neighbour, ours streamed, ours streamed with the intended path; and how far ours streamed faces from the truth (mean heading difference; read it loosely for falls, where a body on the ground has no clear facing).\n"
    );
    let _ = writeln!(
        s,
        "| motion | outcome | queries | no reaction | ours, played clip | pose nearest | ours | ours, with path | ours heading ° |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for motion in [MotionType::Walk, MotionType::Run, MotionType::Jump] {
        for outcome in [O::Sway, O::Step, O::Stumble, O::Fall] {
            let pick = |m: Method| -> Vec<&Outcome> {
                report
                    .outcomes
                    .iter()
                    .filter(|o| o.method == m && of.get(&o.query) == Some(&(motion, outcome)))
                    .collect()
            };
            let n = pick(Method::Ours).len();
            if n == 0 {
                continue;
            }
            let cells: Vec<String> = methods
                .iter()
                .map(|&m| {
                    let v: Vec<f32> = pick(m).iter().map(|o| o.mpjpe_cm).collect();
                    format!("{:.2}", mean(&v))
                })
                .collect();
            let heading: Vec<f32> = pick(Method::Ours).iter().map(|o| o.heading_deg).collect();
            let _ = writeln!(
                s,
                "| {} | {} | {n} | {} | {:.1} |",
                motion.as_str(),
                outcome.as_str(),
                cells.join(" | "),
                mean(&heading)
            );
        }
    }
}

/// The report as a Markdown document; `dataset` names the data the figures come from.
pub fn to_markdown(report: &EvalReport, dataset: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# recoil evaluation\n");
    let _ = writeln!(
        s,
        "Data: {dataset}. {} clips, {} perturbation events; {} leave-one-out queries ({} skipped: less than 0.4 s of history or 1.5 s of future in the clip). Metrics over the {:.1} s after the push; the query's whole base capture is excluded from the candidates: the capture itself and every window simulated on it, at any push time. \"with force %\": the continuation's centre of mass 0.5 s after the push is further along the push than the unperturbed base capture's (queries whose twin in the base capture is known). \"same outcome %\": the retrieved reaction's outcome (sway, step, stumble, fall) is the query's (when both are labelled).\n",
        report.clips, report.events, report.queries, report.skipped, report.window
    );
    let _ = writeln!(
        s,
        "| method | queries | MPJPE cm (mean) | MPJPE cm (median) | root cm | heading ° | same joint % | same strength % | same direction % | same type % | with force % | same outcome % | smoothness (peak/p99) | foot skate cm | µs/query p50 | µs/query p99 |"
    );
    let _ = writeln!(
        s,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for (m, os) in rows(report) {
        let f = |g: fn(&Outcome) -> f32| os.iter().map(|o| g(o)).collect::<Vec<f32>>();
        let pct = |i: usize| {
            if os.is_empty() {
                f32::NAN
            } else {
                100.0 * os.iter().filter(|o| o.same_labels[i]).count() as f32 / os.len() as f32
            }
        };
        let labels = if m == Method::NoReaction {
            "– | – | – | –".to_string()
        } else {
            format!(
                "{:.0} | {:.0} | {:.0} | {:.0}",
                pct(0),
                pct(1),
                pct(2),
                pct(3)
            )
        };
        let us = f(|o| o.total_us as f32);
        let judged: Vec<bool> = os.iter().filter_map(|o| o.with_force).collect();
        let outcome: Vec<bool> = os.iter().filter_map(|o| o.same_outcome).collect();
        let _ = writeln!(
            s,
            "| {} | {} | {:.2} | {:.2} | {:.2} | {:.1} | {} | {} | {} | {:.2} | {:.1} | {:.0} | {:.0} |",
            m.name(),
            os.len(),
            mean(&f(|o| o.mpjpe_cm)),
            percentile(&f(|o| o.mpjpe_cm), 0.5),
            mean(&f(|o| o.root_cm)),
            mean(&f(|o| o.heading_deg)),
            labels,
            share(&judged),
            share(&outcome),
            mean(&f(|o| o.smooth_ratio)),
            mean(&f(|o| o.skate_cm)),
            percentile(&us, 0.5),
            percentile(&us, 0.99),
        );
    }
    let _ = writeln!(
        s,
        "\nStage times of the paper's method and ours (µs, mean): "
    );
    for m in [Method::Paper, Method::Ours] {
        let os: Vec<&Outcome> = report.outcomes.iter().filter(|o| o.method == m).collect();
        let g = |h: fn(&Outcome) -> u64| mean(&os.iter().map(|o| h(o) as f32).collect::<Vec<_>>());
        let _ = writeln!(
            s,
            "- {}: motion {:.0}, classify {:.0}, predict {:.0}, locate {:.0}, retrieve {:.0}, blend {:.0}",
            m.name(),
            g(|o| o.timings.motion_us),
            g(|o| o.timings.classify_us),
            g(|o| o.timings.predict_us),
            g(|o| o.timings.locate_us),
            g(|o| o.timings.retrieve_us),
            g(|o| o.timings.blend_us)
        );
    }
    kind_table(&mut s, report);
    outcome_table(&mut s, report);
    let refs = &report.references;
    let _ = writeln!(
        s,
        "\nThe ground truth itself, for reference: smoothness {:.2}, foot skate {:.1} cm, with force {} %.",
        mean(&refs.iter().map(|r| r.smooth_ratio).collect::<Vec<_>>()),
        mean(&refs.iter().map(|r| r.skate_cm).collect::<Vec<_>>()),
        share(&refs.iter().filter_map(|r| r.with_force).collect::<Vec<_>>())
    );
    let labelled: Vec<crate::labels::Outcome> = refs.iter().filter_map(|r| r.outcome).collect();
    if !labelled.is_empty() {
        let count = |o| labelled.iter().filter(|&&l| l == o).count();
        use crate::labels::Outcome as O;
        let _ = writeln!(
            s,
            "Outcomes of the queries' ground truth: sway {}, step {}, stumble {}, fall {}.",
            count(O::Sway),
            count(O::Step),
            count(O::Stumble),
            count(O::Fall)
        );
    }
    motion_lines(&mut s, report);
    let _ = writeln!(
        s,
        "\nSmoothness is the peak joint angular acceleration in the blend window over the capture's own 99th percentile (≤ 1: no harsher than the capture). Foot skate sums the horizontal travel of feet within 5 cm of the clip's ground level."
    );
    s
}

/// How often the motion type of the queries' histories was right: ours (the engine's setting)
/// and the analysis classifier, against the clip's label and against what the history really
/// shows ([`crate::analysis::motion::WindowTruth`]).
fn motion_lines(s: &mut String, report: &EvalReport) {
    let ours: std::collections::HashMap<i64, crate::labels::MotionType> = report
        .outcomes
        .iter()
        .filter(|o| o.method == Method::Ours)
        .filter_map(|o| Some((o.query, o.motion?)))
        .collect();
    let refs = &report.references;
    if refs.is_empty() {
        return;
    }
    let pct = |hits: usize, n: usize| {
        format!(
            "{:.0} % ({hits} of {n})",
            100.0 * hits as f32 / n.max(1) as f32
        )
    };
    let rate = |got: &dyn Fn(&Reference) -> Option<crate::labels::MotionType>,
                want: &dyn Fn(&Reference) -> crate::labels::MotionType| {
        let judged: Vec<bool> = refs
            .iter()
            .filter_map(|r| Some(got(r)? == want(r)))
            .collect();
        pct(judged.iter().filter(|&&b| b).count(), judged.len())
    };
    let vote = |r: &Reference| ours.get(&r.query).copied();
    let classifier = |r: &Reference| Some(r.classified);
    let label = |r: &Reference| r.label;
    let window = |r: &Reference| r.window_motion;
    let differ = refs.iter().filter(|r| r.label != r.window_motion).count();
    let against = format!(
        "Motion type classified from the query's history, against its event's label / against \
         what the history itself shows (`motion::WindowTruth` on the base capture, the rule of \
         tests/analysis_online.rs; {differ} of {} histories show another motion than their \
         event's label)",
        refs.len()
    );
    let _ = match report.motion_neighbours {
        0 => writeln!(
            s,
            "{against}: ours (the analysis classifier, `engine.motion_neighbours = 0`) {} / {}.",
            rate(&vote, &label),
            rate(&vote, &window),
        ),
        k => writeln!(
            s,
            "{against}: ours (a vote of the {k} pose-nearest events, \
             `engine.motion_neighbours = {k}`) {} / {}; the analysis classifier on the same \
             history {} / {}.",
            rate(&vote, &label),
            rate(&vote, &window),
            rate(&classifier, &label),
            rate(&classifier, &window),
        ),
    };
}
