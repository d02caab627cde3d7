//! The middle panel of a push plot: COM paths and foot landings seen from above, in the
//! heading frame of the push (see `plot.rs` for the legend).

use glam::Vec3;
use plotters::prelude::*;

use crate::mocap::Clip;
use crate::mocap::kinematics::{GlobalPoses, Heading};
use crate::mocap::names::{self, Role, Side};
use crate::physics::sim::SimResult;

type Area<'b> = DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>;

/// Draws the panel on `area`; `cap_com` is the captured COM per frame, `h` the heading at the
/// push.
pub fn draw(
    area: &Area<'_>,
    capture: &Clip,
    cap_poses: &GlobalPoses,
    (cap_com, h): (&[Vec3], &Heading),
    r: &SimResult,
) -> Result<(), Box<dyn std::error::Error>> {
    let pf = r.push_frame_in_window;
    let origin = cap_com[pf];
    // Ground coordinates (X, Z) of a world point in the heading frame, from the COM at the push.
    let g = |p: Vec3| {
        let l = h.to_local_dir(p - origin);
        (l.x, l.z)
    };
    let sim: Vec<(f32, f32)> = r.com.iter().map(|p| g(*p)).collect();
    let cap: Vec<(f32, f32)> = cap_com.iter().map(|p| g(*p)).collect();
    let skel = &capture.skeleton;
    let feet = [Side::Left, Side::Right].map(|s| names::find(skel, Role::Foot, s));
    let frame = |t: f32| ((t / r.clip.frame_time).round() as usize).min(r.clip.frames() - 1);
    let steps: Vec<((f32, f32), Option<(f32, f32)>, usize, bool)> = r
        .footsteps
        .iter()
        .map(|s| {
            let captured = feet[s.side].map(|j| g(cap_poses.position(frame(s.time), j)));
            (g(s.position), captured, s.side, s.recovery)
        })
        .collect();
    let all = sim.iter().chain(&cap).copied();
    let (mut lo, mut hi) = ((f32::MAX, f32::MAX), (f32::MIN, f32::MIN));
    for (x, z) in all.chain(steps.iter().map(|s| s.0)) {
        (lo, hi) = ((lo.0.min(x), lo.1.min(z)), (hi.0.max(x), hi.1.max(z)));
    }
    // Equal scales: the panel is 900 × 550 px; pad the shorter span.
    let (cx, cz) = ((lo.0 + hi.0) * 0.5, (lo.1 + hi.1) * 0.5);
    let (w, _) = area.dim_in_pixel();
    let (_, ph) = area.dim_in_pixel();
    let aspect = w as f32 / ph.max(1) as f32;
    let half_z = ((hi.1 - lo.1) * 0.55)
        .max((hi.0 - lo.0) * 0.55 / aspect)
        .max(0.3);
    let half_x = half_z * aspect;
    // Seen from above with forward up: the body's left (+X) is on the screen's left.
    let font = super::plot::FONT;
    let mut c = ChartBuilder::on(area)
        .margin(12)
        .caption(
            "from above, heading frame at the push: COM simulated (black, red after the push) \
             and captured (grey); feet after the push",
            (font, 15),
        )
        .x_label_area_size(32)
        .y_label_area_size(56)
        .build_cartesian_2d((cx + half_x)..(cx - half_x), (cz - half_z)..(cz + half_z))?;
    c.configure_mesh()
        .disable_mesh()
        .x_desc("X, to the body's left (m)")
        .y_desc("Z, forward (m)")
        .label_style((font, 12))
        .draw()?;
    let grey = RGBColor(170, 170, 170);
    c.draw_series(LineSeries::new(cap.iter().copied(), grey.stroke_width(1)))?;
    c.draw_series(LineSeries::new(
        sim[..=pf].iter().copied(),
        BLACK.stroke_width(3),
    ))?;
    c.draw_series(LineSeries::new(
        sim[pf..].iter().copied(),
        RED.stroke_width(3),
    ))?;
    let dots = (((cx - half_x) / 0.5).ceil() as i32..=((cx + half_x) / 0.5).floor() as i32)
        .flat_map(|i| {
            (((cz - half_z) / 0.5).ceil() as i32..=((cz + half_z) / 0.5).floor() as i32)
                .map(move |k| (i as f32 * 0.5, k as f32 * 0.5))
        });
    c.draw_series(dots.map(|p| Circle::new(p, 2, grey.filled())))?;
    c.draw_series(std::iter::once(Cross::new(
        (0.0, 0.0),
        8,
        BLACK.stroke_width(2),
    )))?;
    // The legend of the markers, drawn once each (off the data: nothing is at the origin's
    // far corner), then the markers themselves.
    let legend: [(&str, ShapeStyle, bool); 4] = [
        ("push (at the COM)", BLACK.stroke_width(2), false),
        (
            "left foot lands: simulated (filled), captured (ring)",
            BLUE.filled(),
            true,
        ),
        (
            "right foot lands: simulated (filled), captured (ring)",
            MAGENTA.filled(),
            true,
        ),
        ("recovery step (black ring)", BLACK.stroke_width(2), true),
    ];
    for (name, style, round) in legend {
        c.draw_series(std::iter::empty::<Circle<(f32, f32), i32>>())?
            .label(name)
            .legend(
                move |(x, y)| -> DynElement<'static, BitMapBackend<'_>, (i32, i32)> {
                    if round {
                        Circle::new((x + 8, y), 5, style).into_dyn()
                    } else {
                        Cross::new((x + 8, y), 5, style).into_dyn()
                    }
                },
            );
    }
    for (at, captured, side, recovery) in steps {
        let col = if side == 0 { BLUE } else { MAGENTA };
        if let Some(p) = captured {
            c.draw_series(std::iter::once(Circle::new(p, 6, col.stroke_width(2))))?;
        }
        c.draw_series(std::iter::once(Circle::new(at, 6, col.filled())))?;
        if recovery {
            c.draw_series(std::iter::once(Circle::new(at, 9, BLACK.stroke_width(2))))?;
        }
    }
    super::plot::legend(&mut c)
}
