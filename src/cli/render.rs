//! `recoil render FILE.bvh --out frames.png [--gif]`: offline pictures of a capture for reports
//! and CI, drawn without text (the push plots of `simulate-pushes --plot` have theirs).
//!
//! The PNG is a contact sheet: a row of stick-figure panels at evenly spaced frames (side view,
//! looking across the clip's direction of travel; ground line grey, left limbs blue, right
//! limbs magenta, the rest black), and under it the quantities the viewer plots, from the same
//! [`crate::analysis::trace`]: total joint angular momentum |L| over time (heading frame, 1/6 s
//! samples; grey ticks mark the panels' frames) and the centre-of-mass path from above.
//! `--gif` writes an animation of the figure instead (about 15 frames per second).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use glam::Vec3;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::analysis::trace::{self, Trace};
use crate::mocap::clip::LoadOptions;
use crate::mocap::kinematics::{GlobalPoses, forward_kinematics};
use crate::mocap::names::{self, Side};
use crate::mocap::{Clip, Skeleton};
use crate::physics::body::BodyModel;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The capture (BVH, or gzip-compressed BVH).
    pub file: PathBuf,
    /// The picture to write (PNG; GIF with --gif).
    #[arg(long)]
    pub out: PathBuf,
    /// Write an animated GIF instead of the contact sheet.
    #[arg(long)]
    pub gif: bool,
    /// Panels in the contact sheet.
    #[arg(long, default_value_t = 8)]
    pub panels: usize,
}

/// Pixels of one panel of the sheet (and of the GIF).
const PANEL: (u32, u32) = (220, 300);
/// Height of the plots row under the panels.
const PLOTS: u32 = 220;

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type Res = Result<(), Box<dyn std::error::Error>>;

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        (1..=40).contains(&args.panels),
        "--panels {} must be in [1, 40]",
        args.panels
    );
    let mut clip = crate::mocap::bvh::read_file(&args.file)?;
    let skip = usize::from(clip.starts_with_rest_pose());
    clip.apply(&LoadOptions {
        skip_frames: skip,
        ..Default::default()
    });
    anyhow::ensure!(
        clip.frames() >= 2,
        "{}: fewer than 2 frames",
        args.file.display()
    );
    let g = forward_kinematics(&clip);
    let view = View::of(&clip.skeleton, &g);
    let drawn = if args.gif {
        gif(&args, &clip, &g, &view)
    } else {
        let body = BodyModel::default_for(&clip.skeleton);
        sheet(&args, &clip, &g, &view, &trace::trace(&body, &clip))
    };
    drawn
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("drawing {}", args.out.display()))?;
    eprintln!("recoil: wrote {}", args.out.display());
    Ok(ExitCode::SUCCESS)
}

/// The side view: positions projected on the plane of the travel direction and up.
struct View {
    /// Horizontal screen axis (unit, on the ground).
    across: Vec3,
    /// Metres shown per panel, vertically and horizontally.
    span: f32,
    colours: Vec<RGBColor>,
}

impl View {
    fn of(skel: &Skeleton, g: &GlobalPoses) -> Self {
        let n = g.joints;
        let (a, b) = (g.positions[0], g.positions[(g.frames() - 1) * n]);
        let travel = Vec3::new(b.x - a.x, 0.0, b.z - a.z);
        let across = if travel.length() > 0.2 {
            travel.normalize()
        } else {
            Vec3::X
        };
        let top = g.positions.iter().map(|p| p.y).fold(0.5f32, f32::max);
        let colours = names::roles(skel)
            .into_iter()
            .map(|(_, side)| match side {
                Side::Left => BLUE,
                Side::Right => MAGENTA,
                Side::Center => BLACK,
            })
            .collect();
        Self {
            across,
            span: top * 1.15,
            colours,
        }
    }

    /// Frame `f` as one figure in `area`, centred on its root.
    fn figure(&self, area: &Area, skel: &Skeleton, g: &GlobalPoses, f: usize) -> Res {
        let (w, h) = area.dim_in_pixel();
        let s = h as f32 / self.span;
        let n = g.joints;
        let pos = &g.positions[f * n..(f + 1) * n];
        let cx = pos[0].dot(self.across);
        let at = |p: Vec3| {
            let x = w as f32 / 2.0 + (p.dot(self.across) - cx) * s;
            let y = h as f32 - 8.0 - p.y * s;
            (x as i32, y as i32)
        };
        let ground = h as i32 - 8;
        area.draw(&PathElement::new(
            [(0, ground), (w as i32, ground)],
            RGBColor(170, 170, 170).stroke_width(2),
        ))?;
        for j in 1..n {
            let Some(p) = skel.parents[j] else { continue };
            let style = self.colours[j].stroke_width(3);
            area.draw(&PathElement::new([at(pos[p]), at(pos[j])], style))?;
        }
        Ok(())
    }
}

/// Evenly spaced frames, first to last.
fn picks(frames: usize, panels: usize) -> Vec<usize> {
    if panels == 1 {
        return vec![0];
    }
    (0..panels)
        .map(|i| i * (frames - 1) / (panels - 1))
        .collect()
}

fn sheet(args: &Args, clip: &Clip, g: &GlobalPoses, view: &View, t: &Trace) -> Res {
    let size = (PANEL.0 * args.panels as u32, PANEL.1 + PLOTS);
    let root = BitMapBackend::new(&args.out, size).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, bottom) = root.split_vertically(PANEL.1);
    let frames = picks(clip.frames(), args.panels);
    for (area, &f) in top.split_evenly((1, args.panels)).iter().zip(&frames) {
        view.figure(area, &clip.skeleton, g, f)?;
    }
    let (left, right) = bottom.split_horizontally(size.0 * 3 / 5);
    momentum_plot(&left, clip, t, &frames)?;
    com_plot(&right, t)?;
    root.present()?;
    Ok(())
}

/// Σ|L| over the joints against time, with the panels' frames marked.
fn momentum_plot(area: &Area, clip: &Clip, t: &Trace, frames: &[usize]) -> Res {
    let total: Vec<(f32, f32)> = (0..t.momentum.len())
        .map(|s| (s as f32 * t.interval, t.magnitudes(s).iter().sum()))
        .collect();
    let top = total.iter().map(|p| p.1).fold(0.1f32, f32::max) * 1.1;
    let end = clip.duration().max(t.interval);
    let mut c = ChartBuilder::on(area)
        .margin(14)
        .build_cartesian_2d(0f32..end, 0f32..top)?;
    let grey = RGBColor(190, 190, 190);
    for &f in frames {
        let x = f as f32 * clip.frame_time;
        c.draw_series(LineSeries::new([(x, 0.0), (x, top)], grey.stroke_width(1)))?;
    }
    c.draw_series(LineSeries::new(
        [(0.0, 0.0), (end, 0.0)],
        BLACK.stroke_width(1),
    ))?;
    c.draw_series(LineSeries::new(
        total,
        RGBColor(224, 123, 57).stroke_width(3),
    ))?;
    Ok(())
}

/// The COM path from above (x right, z down), equal scales.
fn com_plot(area: &Area, t: &Trace) -> Res {
    let pts: Vec<(f32, f32)> = t.com.iter().map(|c| (c[0], c[2])).collect();
    let (mut x0, mut x1, mut z0, mut z1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
    for &(x, z) in &pts {
        (x0, x1, z0, z1) = (x0.min(x), x1.max(x), z0.min(z), z1.max(z));
    }
    let (w, h) = area.dim_in_pixel();
    let aspect = w as f32 / h.max(1) as f32;
    let half = ((x1 - x0) / aspect).max(z1 - z0).max(0.5) * 0.55;
    let (cx, cz) = ((x0 + x1) / 2.0, (z0 + z1) / 2.0);
    let mut c = ChartBuilder::on(area)
        .margin(14)
        .build_cartesian_2d(cx - half * aspect..cx + half * aspect, cz + half..cz - half)?;
    c.draw_series(LineSeries::new(pts.clone(), BLACK.stroke_width(2)))?;
    if let Some(&p) = pts.first() {
        c.draw_series([Circle::new(p, 5, RGBColor(60, 160, 80).filled())])?;
    }
    Ok(())
}

fn gif(args: &Args, clip: &Clip, g: &GlobalPoses, view: &View) -> Res {
    let step = ((1.0 / 15.0) / clip.frame_time).round().max(1.0) as usize;
    let delay = (step as f32 * clip.frame_time * 1000.0).round() as u32;
    let root = BitMapBackend::gif(&args.out, PANEL, delay)?.into_drawing_area();
    for f in (0..clip.frames()).step_by(step) {
        root.fill(&WHITE)?;
        view.figure(&root, &clip.skeleton, g, f)?;
        root.present()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn panels_span_the_clip() {
        assert_eq!(super::picks(100, 1), vec![0]);
        assert_eq!(super::picks(100, 3), vec![0, 49, 99]);
        assert_eq!(super::picks(5, 5), vec![0, 1, 2, 3, 4]);
    }
}
