//! A PNG of one simulated push, titled with the push and its outcome, each panel with its own
//! caption, axes and legend (text in DejaVu Sans, embedded: no system font is assumed):
//! top, the COM deviation from the capture (heading frame at the push: red = sideways X,
//! blue = forward Z, green = vertical Y, m); middle, the ground seen from above in the heading
//! frame of the push (right = the body's left, +X; up = forward, +Z; equal scales, one dot
//! every 0.5 m): the simulated COM path (thick black, red from the push on) beside the captured
//! one (thin grey), the push (black cross), and every foot landing after it (filled: left blue,
//! right magenta; a recovery step has a black ring) with the captured foot at the same instant
//! (hollow, same colour); bottom, per-joint angular momentum magnitude
//! (kg·m²/s) of the root (black), the struck joint (red; a struck root stays black), the left
//! (blue) and right (magenta) upper arms (a struck arm is red): thick = simulated, thin =
//! capture. Grey vertical lines: the push's start and end; black horizontal line: zero.

use std::path::Path;

use anyhow::Context as _;
use glam::Vec3;
use plotters::prelude::*;

use crate::mocap::kinematics::{Heading, HeadingRule};
use crate::mocap::names::{self, Role, Side};
use crate::mocap::{Clip, kinematics};
use crate::physics::body::BodyModel;
use crate::physics::momentum;
use crate::physics::sim::SimResult;

const SIZE: (u32, u32) = (900, 1100);

/// The font family every label is drawn in.
pub(super) const FONT: &str = crate::cli::PLOT_FONT;

/// Writes the plot of push `r` on `capture` to `path`, titled `title` (the push and its outcome).
pub fn write(
    path: &Path,
    title: &str,
    capture: &Clip,
    r: &SimResult,
    body: &BodyModel,
) -> anyhow::Result<()> {
    crate::cli::plot_fonts()?;
    draw(path, title, capture, r, body)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("plotting {}", path.display()))
}

fn draw(
    path: &Path,
    title: &str,
    capture: &Clip,
    r: &SimResult,
    body: &BodyModel,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, (FONT, 18))?;
    let (top, rest) = root.split_vertically(SIZE.1 / 4);
    let (middle, bottom) = rest.split_vertically(SIZE.1 / 2);
    let dt = r.clip.frame_time;
    let t: Vec<f32> = (0..r.clip.frames()).map(|f| f as f32 * dt).collect();
    let t_push = r.push_frame_in_window as f32 * dt;
    let t_end = t.last().copied().unwrap_or(1.0);
    // COM deviation in the heading frame of the push.
    let cap_poses = kinematics::forward_kinematics(capture);
    let cap_com = momentum::whole_body(body, &cap_poses, dt).com;
    let pf = r.push_frame_in_window;
    let rule = HeadingRule::for_skeleton(&capture.skeleton);
    let h = Heading::of(
        &rule,
        cap_poses.frame_positions(pf),
        cap_poses.frame_orientations(pf),
    );
    let dev: Vec<Vec3> = r
        .com
        .iter()
        .zip(&cap_com)
        .map(|(s, c)| h.to_local_dir(*s - *c))
        .collect();
    let span = dev
        .iter()
        .map(|v| v.abs().max_element())
        .fold(0.01f32, f32::max);
    let text = Labels {
        caption: "COM deviation from the capture (heading frame at the push)",
        y: "m",
    };
    panel(&top, text, t_end, (-span, span), t_push, r, |c| {
        for (k, color, name) in [
            (0, RED, "sideways (+X = left)"),
            (2, BLUE, "forward (+Z)"),
            (1, GREEN, "vertical (+Y)"),
        ] {
            let pts = t.iter().zip(&dev).map(|(x, v)| (*x, v[k]));
            c.draw_series(LineSeries::new(pts, color.stroke_width(2)))?
                .label(name)
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2))
                });
        }
        Ok(())
    })?;
    super::plot_path::draw(&middle, capture, &cap_poses, (&cap_com, &h), r)?;
    // Per-joint momentum magnitudes.
    let (_, sim_l, _) = momentum::clip_momenta(body, &r.clip);
    let (_, cap_l, _) = momentum::clip_momenta(body, capture);
    let n = r.clip.joints();
    let skel = &capture.skeleton;
    let mut joints: Vec<(usize, RGBColor, &str)> = Vec::new();
    for (j, col, name) in [
        (Some(0), BLACK, "root"),
        (Some(r.joint), RED, "struck joint"),
        (
            names::find(skel, Role::UpperArm, Side::Left),
            BLUE,
            "left upper arm",
        ),
        (
            names::find(skel, Role::UpperArm, Side::Right),
            MAGENTA,
            "right upper arm",
        ),
    ] {
        if let Some(j) = j.filter(|j| !joints.iter().any(|(k, _, _)| k == j)) {
            joints.push((j, col, name));
        }
    }
    let top_l = joints
        .iter()
        .flat_map(|&(j, _, _)| (0..r.clip.frames()).map(move |f| f * n + j))
        .map(|k| sim_l[k].length().max(cap_l[k].length()))
        .fold(0.01f32, f32::max);
    let text = Labels {
        caption: "angular momentum |L| per joint (thick: simulated, thin: capture)",
        y: "kg·m²/s",
    };
    panel(&bottom, text, t_end, (0.0, top_l), t_push, r, |c| {
        for &(j, col, name) in &joints {
            let series = |l: &[Vec3]| {
                (0..r.clip.frames())
                    .map(|f| (t[f], l[f * n + j].length()))
                    .collect::<Vec<_>>()
            };
            c.draw_series(LineSeries::new(series(&sim_l), col.stroke_width(3)))?
                .label(name)
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], col.stroke_width(3)));
            c.draw_series(LineSeries::new(
                series(&cap_l),
                col.mix(0.5).stroke_width(1),
            ))?;
        }
        Ok(())
    })?;
    root.present()?;
    Ok(())
}

pub(super) type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf32, plotters::coord::types::RangedCoordf32>,
>;

/// A time panel's caption and its y axis's unit.
#[derive(Clone, Copy)]
struct Labels {
    caption: &'static str,
    y: &'static str,
}

/// One panel: caption, axes (time in s), zero line, push start/end lines, the caller's series
/// and their legend.
fn panel<'b>(
    area: &DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    text: Labels,
    t_end: f32,
    y: (f32, f32),
    t_push: f32,
    r: &SimResult,
    series: impl FnOnce(&mut Chart<'_, 'b>) -> Result<(), Box<dyn std::error::Error>>,
) -> Result<(), Box<dyn std::error::Error>> {
    let mut c = ChartBuilder::on(area)
        .margin(12)
        .caption(text.caption, (FONT, 15))
        .x_label_area_size(32)
        .y_label_area_size(56)
        .build_cartesian_2d(0f32..t_end, y.0 * 1.1..y.1 * 1.1)?;
    c.configure_mesh()
        .light_line_style(RGBColor(235, 235, 235))
        .x_desc("time (s); grey lines: the push starts and ends")
        .y_desc(text.y)
        .label_style((FONT, 12))
        .draw()?;
    let grey = RGBColor(160, 160, 160);
    let t_stop = t_push + r.push_duration;
    for x in [t_push, t_stop] {
        c.draw_series(LineSeries::new([(x, y.0), (x, y.1)], grey.stroke_width(1)))?;
    }
    c.draw_series(LineSeries::new(
        [(0.0, 0.0), (t_end, 0.0)],
        BLACK.stroke_width(1),
    ))?;
    // One tick per second on the zero line.
    let ticks = (0..=t_end as usize).map(|s| (s as f32, 0.0));
    c.draw_series(ticks.map(|p| Circle::new(p, 3, BLACK.filled())))?;
    series(&mut c)?;
    legend(&mut c)
}

/// The legend of a chart's labelled series, in its upper right corner.
pub(super) fn legend<'a, 'b: 'a>(c: &mut Chart<'a, 'b>) -> Result<(), Box<dyn std::error::Error>> {
    c.configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(200, 200, 200))
        .label_font((FONT, 12))
        .draw()?;
    Ok(())
}
