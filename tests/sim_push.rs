//! Physics of a push: COM velocity change ≈ J/m, stronger pushes deviate more, no explosion,
//! feet stay out of the ground, and the body comes back toward the capture.

use glam::Vec3;
use recoil::labels::{Direction, Exertion, Strength};
use recoil::mocap::{Clip, LoadOptions, Scale, bvh};
use recoil::physics::body::BodyModel;
use recoil::physics::sim::{PushSpec, SimConfig, SimResult, metrics, simulate_push};

fn load(rel: &str, skip: usize, scale: f32) -> Clip {
    let dir = recoil::mocap::data_dir().expect("shared mocap data");
    let mut c = bvh::read_file(dir.join(rel)).unwrap();
    c.apply(&LoadOptions {
        scale: Scale::Fixed(scale),
        fps: None,
        skip_frames: skip,
        ..Default::default()
    });
    c
}

fn push(frame: usize, exertion: Exertion, impulse: f32, dir: Direction) -> PushSpec {
    PushSpec {
        frame,
        exertion,
        impulse,
        direction: dir.unit_force(),
        duration: 0.1,
    }
}

/// COM velocity change over the push, pushed minus unpushed, in the world.
fn delta_v(pushed: &SimResult, base: &SimResult, frames: usize) -> Vec3 {
    let p = pushed.push_frame_in_window;
    let d = |r: &SimResult| r.com_velocity[p + frames] - r.com_velocity[p];
    d(pushed) - d(base)
}

#[test]
fn com_velocity_jumps_by_impulse_over_mass() {
    let clip = load("lafan1/segments/walk1_subject1_walk2.bvh", 0, 0.01);
    let body = BodyModel::default_for(&clip.skeleton);
    let cfg = SimConfig::default();
    let base = simulate_push(
        &clip,
        &body,
        &push(90, Exertion::Waist, 0.0, Direction::Back),
        &cfg,
    )
    .unwrap();
    // 0.1 s = 3 frames at 30 fps.
    for (ex, dir) in [
        (Exertion::Waist, Direction::Back),
        (Exertion::Back, Direction::Front),
        (Exertion::LeftShoulder, Direction::Right),
        (Exertion::RightShoulder, Direction::Left),
    ] {
        let j = Strength::B.nominal_impulse();
        let r = simulate_push(&clip, &body, &push(90, ex, j, dir), &cfg).unwrap();
        let dv = delta_v(&r, &base, 3);
        let along = dv.dot(r.force_world.normalize());
        let expect = j / body.total_mass;
        eprintln!(
            "{ex} {dir}: Δv along force {along:.3} m/s (expected {expect:.3}), off-axis {:.3}",
            (dv - r.force_world.normalize() * along).length()
        );
        assert!(
            (along - expect).abs() < 0.2 * expect,
            "{ex} {dir}: Δv {along} vs J/m {expect}"
        );
    }
}

#[test]
fn stronger_pushes_deviate_more_and_recover() {
    let clip = load("lafan1/segments/walk1_subject1_walk2.bvh", 0, 0.01);
    let body = BodyModel::default_for(&clip.skeleton);
    let cfg = SimConfig::default();
    let base = simulate_push(
        &clip,
        &body,
        &push(90, Exertion::Back, 0.0, Direction::Left),
        &cfg,
    )
    .unwrap();
    let mut last = 0.0;
    for s in Strength::ALL {
        let r = simulate_push(
            &clip,
            &body,
            &push(90, Exertion::Back, s.nominal_impulse(), Direction::Left),
            &cfg,
        )
        .unwrap();
        let p = r.push_frame_in_window;
        let peak = metrics::peak_deviation(&r.com, &base.com, p);
        let fps = clip.fps();
        let late = (p + (1.5 * fps) as usize).min(r.com.len() - 1);
        let end_dev = (r.com[late] - base.com[late]).length();
        let err = metrics::per_frame_error(&r.clip, &base.clip);
        eprintln!(
            "{s}: peak COM deviation {:.1} cm, at +1.5 s {:.1} cm, pose error peak {:.1} cm end {:.1} cm, sink {:.2} cm",
            peak * 100.0,
            end_dev * 100.0,
            err.iter().fold(0.0f32, |a, b| a.max(*b)) * 100.0,
            err[late] * 100.0,
            r.max_sink * 100.0
        );
        assert!(r.clip.rotations.iter().all(|q| q.is_finite()));
        assert!(peak > last, "{s}: peak {peak} not above {last}");
        assert!(
            end_dev < 0.5 * peak,
            "{s}: no recovery ({end_dev} of {peak})"
        );
        assert!(r.max_sink < 0.02, "{s}: sank {} m", r.max_sink);
        last = peak;
    }
}

/// A firm push on a walk: once it lands nothing external holds the body (the support stays
/// at 0 for the rest of the window), the COM leaves the captured path by at least 20 cm and
/// along the force, and its velocity changes by J/m (within 30 %) over the first 0.2 s.
#[test]
fn strength_c_push_on_a_walk_is_physical() {
    let clip = load("lafan1/segments/walk1_subject1_walk2.bvh", 0, 0.01);
    let body = BodyModel::default_for(&clip.skeleton);
    let cfg = SimConfig::physical();
    for (ex, dir) in [
        (Exertion::Back, Direction::Back),
        (Exertion::Back, Direction::Front),
        (Exertion::LeftShoulder, Direction::Left),
        (Exertion::RightShoulder, Direction::Right),
    ] {
        let j = Strength::C.nominal_impulse();
        let r = simulate_push(&clip, &body, &push(90, ex, j, dir), &cfg).unwrap();
        let p = r.push_frame_in_window;
        let capture = clip.slice(r.window_start, r.window_start + r.clip.frames());
        let cap_com = metrics::com_path(&capture, &body);
        let peak = metrics::peak_horizontal_deviation(&r.com, &cap_com, p);
        let unit = Vec3::new(r.force_world.x, 0.0, r.force_world.z).normalize();
        let dev = |f: usize| (r.com[f] - cap_com[f]).dot(unit);
        let fps = 1.0 / clip.frame_time;
        let at = |s: f32| p + (s * fps).round() as usize;
        let cap_vel = recoil::mocap::kinematics::differentiate(&cap_com, 1, clip.frame_time);
        let dv =
            (r.com_velocity[at(0.2)] - r.com_velocity[p] - cap_vel[at(0.2)] + cap_vel[p]).dot(unit);
        let jm = j / body.total_mass;
        eprintln!(
            "{ex} {dir}: outcome {:?}, peak COM deviation {:.1} cm, along the force at +0.5 s {:.1} cm, \
             at +1.5 s {:.1} cm, dv over 0.2 s {:.2} m/s (J/m {:.2}), recovered at {:?}, fell at {:?}",
            r.outcome,
            peak * 100.0,
            dev(at(0.5)) * 100.0,
            dev(at(1.5)) * 100.0,
            dv,
            jm,
            r.recovered_frame,
            r.fell_frame,
        );
        for s in &r.footsteps {
            eprintln!(
                "  step t={:.2} side {} shift {:.1} cm recovery {}",
                s.time - p as f32 / fps,
                s.side,
                s.shift * 100.0,
                s.recovery
            );
        }
        assert!(r.outcome.is_some(), "{ex} {dir}: no outcome");
        assert!(peak >= 0.20, "{ex} {dir}: peak COM deviation {peak} m");
        assert!(dev(at(0.5)) > 0.05, "{ex} {dir}: not along the force");
        assert!(
            (dv - jm).abs() <= 0.3 * jm,
            "{ex} {dir}: velocity change {dv} against J/m {jm}"
        );
        assert!(
            r.support[..=p].iter().all(|s| *s == 1.0),
            "support before the push"
        );
        assert!(
            r.support[p + 1..].iter().all(|s| *s == 0.0),
            "{ex} {dir}: something holds the body after the push"
        );
        assert!(r.clip.rotations.iter().all(|q| q.is_finite()));
    }
}

/// The outcome follows the strength: a nudge is balanced without falling, a shove far beyond
/// strength C knocks the walker over and it ends on the ground.
#[test]
fn a_nudge_is_kept_and_a_huge_shove_falls() {
    use recoil::labels::Outcome;
    let clip = load("lafan1/segments/walk1_subject1_walk2.bvh", 0, 0.01);
    let body = BodyModel::default_for(&clip.skeleton);
    let cfg = SimConfig::physical();
    let nudge = push(
        90,
        Exertion::Back,
        Strength::A.nominal_impulse(),
        Direction::Back,
    );
    let r = simulate_push(&clip, &body, &nudge, &cfg).unwrap();
    eprintln!(
        "nudge: {:?}, recovered at {:?}",
        r.outcome, r.recovered_frame
    );
    assert!(
        matches!(r.outcome, Some(Outcome::Sway | Outcome::Step)),
        "nudge: {:?}",
        r.outcome
    );
    assert!(r.recovered_frame.is_some());
    let shove = push(90, Exertion::Back, 150.0, Direction::Left);
    let r = simulate_push(&clip, &body, &shove, &cfg).unwrap();
    let last = r.clip.frames() - 1;
    let pelvis = r.clip.root_translation[last].y - r.ground_y;
    let standing = r.clip.root_translation[r.push_frame_in_window].y - r.ground_y;
    eprintln!(
        "shove: {:?}, fell at {:?}, pelvis {:.2} m over the ground at the end ({:.2} m standing)",
        r.outcome, r.fell_frame, pelvis, standing
    );
    assert_eq!(r.outcome, Some(Outcome::Fall));
    assert!(r.fell_frame.is_some());
    assert!(
        pelvis < 0.5 * standing,
        "the fallen body is not on the ground"
    );
}

/// A nudge on a run is kept: the run goes on (sway or a step), it does not fall.
#[test]
fn a_nudge_on_a_run_is_kept() {
    use recoil::labels::Outcome;
    let clip = load("lafan1/segments/run2_subject4_run2.bvh", 0, 0.01);
    let body = BodyModel::default_for(&clip.skeleton);
    let cfg = SimConfig::physical();
    let frame: usize = std::env::var("RECOIL_RUN_FRAME")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1109);
    let r = simulate_push(
        &clip,
        &body,
        &push(
            frame,
            Exertion::Waist,
            Strength::A.nominal_impulse(),
            Direction::Back,
        ),
        &cfg,
    )
    .unwrap();
    eprintln!(
        "run nudge at {frame}: {:?}, recovered at {:?}, fell at {:?}",
        r.outcome, r.recovered_frame, r.fell_frame
    );
    assert!(
        matches!(r.outcome, Some(Outcome::Sway | Outcome::Step)),
        "{:?}",
        r.outcome
    );
}

/// The simulated reaction goes where the push sends it, from each side, in the middle of a
/// swing as at a landing: 0.5 s and 1.5 s after a push, the centre of mass is further along the
/// force than the capture's (heading frame at the push), on a 120 Hz CMU walk, a 30 Hz LAFAN1
/// walk and a LAFAN1 run (the CMU runs are too short for 1.5 s after a push). A quick step that fast-forwarded the capture once sent both side pushes
/// of `07_01` at frame 118 to the same side, and left a push from behind 8 cm behind.
#[test]
fn the_body_goes_the_way_it_is_pushed_from_every_side() {
    use recoil::mocap::kinematics;
    let clips = [
        ("cmu/walk/07_01.bvh", 1, [70, 95, 118]),
        ("lafan1/segments/walk1_subject1_walk2.bvh", 0, [60, 97, 140]),
        ("lafan1/segments/run2_subject4_run2.bvh", 0, [60, 151, 302]),
    ];
    let cfg = SimConfig::physical();
    let (mut cases, mut against) = (0, Vec::new());
    for (rel, skip, frames) in clips {
        let clip = load(rel, skip, 0.01);
        let body = BodyModel::default_for(&clip.skeleton);
        for frame in frames {
            for strength in [Strength::A, Strength::B] {
                for &dir in Direction::ALL {
                    let spec = push(frame, Exertion::Back, strength.nominal_impulse(), dir);
                    let r = simulate_push(&clip, &body, &spec, &cfg).unwrap();
                    let cap = clip.slice(r.window_start, r.window_start + r.clip.frames());
                    let g = kinematics::forward_kinematics(&cap);
                    let com = recoil::physics::momentum::whole_body(&body, &g, clip.frame_time).com;
                    let pf = r.push_frame_in_window;
                    let h = kinematics::headings(&cap.skeleton, &g)[pf];
                    for after in [0.5f32, 1.5] {
                        let f =
                            (pf + (after / clip.frame_time).round() as usize).min(r.com.len() - 1);
                        let d = h.to_local_dir(r.com[f] - com[f]);
                        let along = d.x * dir.unit_force().x + d.z * dir.unit_force().z;
                        cases += 1;
                        if along <= 0.0 {
                            against.push(format!(
                                "{rel} frame {frame} {strength:?} from {dir:?}, {after} s: {:.3} m along ({:?})",
                                along, r.outcome
                            ));
                        }
                    }
                }
            }
        }
    }
    eprintln!(
        "{} of {cases} against the force: {against:#?}",
        against.len()
    );
    assert!(
        against.len() * 100 <= cases,
        "{} of {cases} cases end against the push: {against:#?}",
        against.len()
    );
}
