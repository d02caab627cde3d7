//! The BVH writer: the clip's own channel layout, shortest round-tripping numbers.

use std::fmt::Write as _;

use glam::{EulerRot, Quat, Vec3};

use crate::mocap::clip::Clip;
use crate::mocap::skeleton::Channel;

/// Writes a clip as BVH text. `unit` is the length of one file unit in metres (0.01 writes
/// centimetres; 1.0 keeps the clip's metres).
pub fn to_string(clip: &Clip, unit: f32) -> String {
    let skel = &clip.skeleton;
    let inv = 1.0 / unit;
    let mut out =
        String::with_capacity(64 * skel.len() + clip.frames() * skel.channel_count() * 10);
    out.push_str("HIERARCHY\n");
    let children = skel.children();
    write_joint(&mut out, clip, &children, 0, 0, inv);
    let _ = write!(
        out,
        "MOTION\nFrames: {}\nFrame Time: {}\n",
        clip.frames(),
        clip.frame_time
    );
    let mut row = Vec::with_capacity(skel.channel_count());
    for f in 0..clip.frames() {
        row.clear();
        frame_values(clip, f, inv, &mut row);
        for (i, v) in row.iter().enumerate() {
            if i > 0 {
                out.push(' ');
            }
            let _ = write!(out, "{v}");
        }
        out.push('\n');
    }
    out
}

/// Writes a clip as BVH to `w` (see [`to_string`]).
pub fn write(clip: &Clip, unit: f32, mut w: impl std::io::Write) -> std::io::Result<()> {
    w.write_all(to_string(clip, unit).as_bytes())
}

fn write_joint(
    out: &mut String,
    clip: &Clip,
    children: &[Vec<usize>],
    j: usize,
    depth: usize,
    inv: f32,
) {
    let skel = &clip.skeleton;
    let pad = "\t".repeat(depth);
    let kw = if j == 0 { "ROOT" } else { "JOINT" };
    let o = skel.offsets[j] * inv;
    let _ = writeln!(
        out,
        "{pad}{kw} {}\n{pad}{{\n{pad}\tOFFSET {} {} {}",
        skel.names[j], o.x, o.y, o.z
    );
    let names: Vec<&str> = skel.channels[j].iter().map(|c| c.name()).collect();
    let _ = writeln!(out, "{pad}\tCHANNELS {} {}", names.len(), names.join(" "));
    for &c in &children[j] {
        write_joint(out, clip, children, c, depth + 1, inv);
    }
    for (_, e) in skel.end_sites.iter().filter(|(p, _)| *p == j) {
        let e = *e * inv;
        let _ = writeln!(
            out,
            "{pad}\tEnd Site\n{pad}\t{{\n{pad}\t\tOFFSET {} {} {}\n{pad}\t}}",
            e.x, e.y, e.z
        );
    }
    let _ = writeln!(out, "{pad}}}");
}

/// The channel values of one frame in file order.
fn frame_values(clip: &Clip, f: usize, inv: f32, row: &mut Vec<f32>) {
    let skel = &clip.skeleton;
    let rots = clip.frame_rotations(f);
    for j in 0..skel.len() {
        let t: Vec3 = clip.local_translation(f, j) * inv;
        let chans = &skel.channels[j];
        let rot_axes: Vec<usize> = chans
            .iter()
            .filter(|c| !c.is_position())
            .map(|c| c.axis())
            .collect();
        let angles = euler_angles(rots[j], &rot_axes);
        let mut r = 0;
        for &ch in chans {
            if ch.is_position() {
                row.push(t[ch.axis()]);
            } else {
                row.push(angles[r].to_degrees());
                r += 1;
            }
        }
    }
}

/// Decomposes `q` into angles (radians) about `axes`, applied left to right (q = R₀·R₁·R₂).
/// With fewer than three axes, the missing rotation is dropped (exact when it is zero).
pub fn euler_angles(q: Quat, axes: &[usize]) -> Vec<f32> {
    match axes.len() {
        0 => vec![],
        1 => {
            let (axis, angle) = q.to_axis_angle();
            vec![angle * axis[axes[0]].signum()]
        }
        _ => {
            let a = axes[0];
            let b = axes[1];
            let c = axes.get(2).copied().unwrap_or(3 - a - b);
            let (x, y, z) = q.to_euler(euler_rot(a, b, c));
            let mut v = vec![x, y, z];
            v.truncate(axes.len());
            v
        }
    }
}

/// glam's intrinsic Euler order for rotation about axes a, then b, then c.
fn euler_rot(a: usize, b: usize, c: usize) -> EulerRot {
    match (a, b, c) {
        (0, 1, 2) => EulerRot::XYZ,
        (0, 2, 1) => EulerRot::XZY,
        (1, 0, 2) => EulerRot::YXZ,
        (1, 2, 0) => EulerRot::YZX,
        (2, 0, 1) => EulerRot::ZXY,
        _ => EulerRot::ZYX,
    }
}

/// Channel helper for tests and tools: a standard layout (root XYZ position + ZYX rotation,
/// joints ZYX rotation).
pub fn standard_layout(joints: usize) -> Vec<Vec<Channel>> {
    use Channel::*;
    (0..joints)
        .map(|j| {
            if j == 0 {
                vec![
                    Xposition, Yposition, Zposition, Zrotation, Yrotation, Xrotation,
                ]
            } else {
                vec![Zrotation, Yrotation, Xrotation]
            }
        })
        .collect()
}
