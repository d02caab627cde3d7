use super::*;
use crate::mocap::kinematics::quat_angle;
use glam::{Quat, Vec3};

const SMALL: &str = "HIERARCHY\nROOT hip\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n  JOINT spine\n  {\n    OFFSET 0 10 0\n    CHANNELS 3 Yrotation Xrotation Zrotation\n    End Site\n    {\n      OFFSET 0 5 0\n    }\n  }\n}\nMOTION\nFrames: 2\nFrame Time: 0.5\n1 2 3 10 20 30 40 50 60\n1.5e0 2 3 0 0 0 0 0 90\n";

fn err_of(text: &str) -> BvhError {
    parse_str(text).expect_err("should fail")
}

#[test]
fn reads_a_small_file() {
    let c = parse_str(SMALL).unwrap();
    assert_eq!(c.frames(), 2);
    assert_eq!(c.skeleton.names, vec!["hip", "spine"]);
    assert_eq!(c.skeleton.end_sites, vec![(1, Vec3::new(0.0, 5.0, 0.0))]);
    assert_eq!(c.frame_time, 0.5);
    assert_eq!(c.root_translation[1], Vec3::new(1.5, 2.0, 3.0));
    let want = Quat::from_rotation_z(10f32.to_radians())
        * Quat::from_rotation_x(20f32.to_radians())
        * Quat::from_rotation_y(30f32.to_radians());
    assert!(quat_angle(c.rotations[0], want) < 1e-5);
    let q = c.rotations[3];
    assert!(quat_angle(q, Quat::from_rotation_z(std::f32::consts::FRAC_PI_2)) < 1e-5);
}

#[test]
fn crlf_and_tabs_are_fine() {
    let t = SMALL.replace('\n', "\r\n").replace("  ", "\t");
    assert_eq!(parse_str(&t).unwrap().frames(), 2);
}

#[test]
fn glam_euler_orders_match_channel_composition() {
    let (a, b, c) = (0.3f32, -0.7f32, 1.1f32);
    let r = |axis: usize, v: f32| Quat::from_axis_angle(Vec3::AXES[axis], v);
    for axes in [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ] {
        let q = r(axes[0], a) * r(axes[1], b) * r(axes[2], c);
        let got = writer::euler_angles(q, &axes);
        let back = r(axes[0], got[0]) * r(axes[1], got[1]) * r(axes[2], got[2]);
        assert!(quat_angle(q, back) < 1e-5, "{axes:?}: {got:?}");
        assert!(
            (got[0] - a).abs() < 1e-4 && (got[1] - b).abs() < 1e-4,
            "{axes:?}: {got:?}"
        );
    }
}

#[test]
fn errors_name_the_line() {
    let cases: Vec<(String, usize, fn(&BvhErrorKind) -> bool)> = vec![
        (
            SMALL.replace("Xrotation Yrotation\n", "Wrotation Yrotation\n"),
            5,
            |k| matches!(k, BvhErrorKind::UnknownChannel(_)),
        ),
        (SMALL.replace("40 50 60", "40 50"), 19, |k| {
            matches!(
                k,
                BvhErrorKind::ChannelCount {
                    expected: 9,
                    found: 8
                }
            )
        }),
        (SMALL.replace("40 50 60", "40 x 60"), 19, |k| {
            matches!(k, BvhErrorKind::NotANumber(_))
        }),
        (SMALL.replace("Frames: 2", "Frames: 3"), 20, |k| {
            matches!(
                k,
                BvhErrorKind::TruncatedMotion {
                    expected: 3,
                    found: 2
                }
            )
        }),
        (SMALL.replace("Frames: 2", "Frames: 0"), 17, |k| {
            matches!(k, BvhErrorKind::ZeroFrames)
        }),
        (
            SMALL.replace("Frame Time: 0.5", "Frame Time: -1"),
            18,
            |k| matches!(k, BvhErrorKind::BadFrameTime(_)),
        ),
        (SMALL.replace("JOINT spine", "JOINT hip"), 6, |k| {
            matches!(k, BvhErrorKind::DuplicateJoint(_))
        }),
        (
            SMALL.replace("MOTION", "ROOT other\n{\n}\nMOTION"),
            16,
            |k| matches!(k, BvhErrorKind::MultipleRoots),
        ),
        (SMALL.replace("40 50 60", "40 50 inf"), 19, |k| {
            matches!(k, BvhErrorKind::NotFinite(_))
        }),
        (SMALL.replace("Frames: 2", "Frames: 1"), 20, |k| {
            matches!(k, BvhErrorKind::ExtraFrames { expected: 1 })
        }),
        (
            SMALL[..SMALL.find("MOTION").unwrap()].to_string(),
            16,
            |k| matches!(k, BvhErrorKind::UnexpectedEof { .. }),
        ),
    ];
    for (text, line, check) in cases {
        let e = err_of(&text);
        assert!(check(&e.kind), "wrong kind: {e}");
        assert_eq!(e.line, line, "wrong line for: {e}");
    }
}

#[test]
fn gzip_is_transparent() {
    use std::io::Write;
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    enc.write_all(SMALL.as_bytes()).unwrap();
    let gz = enc.finish().unwrap();
    assert_eq!(parse(&gz).unwrap().frames(), 2);
    assert!(matches!(
        parse(&gz[..gz.len() / 2]).unwrap_err().kind,
        BvhErrorKind::Gzip(_)
    ));
}

#[test]
fn round_trip_small() {
    let a = parse_str(SMALL).unwrap();
    let b = parse_str(&to_string(&a, 1.0)).unwrap();
    assert_eq!(a.skeleton, b.skeleton);
    for (x, y) in a.rotations.iter().zip(&b.rotations) {
        assert!(quat_angle(*x, *y) < 1e-4);
    }
}
