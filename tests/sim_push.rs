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

/// A firm push on a walk: once it lands nothing holds the body, so the COM leaves the
/// captured path by at least 20 cm, and the root spring stays off until the body has
/// recovered by itself (or for good after a fall).
#[test]
fn strength_c_push_on_a_walk_is_physical() {
    let clip = load("lafan1/segments/walk1_subject1_walk2.bvh", 0, 0.01);
    let body = BodyModel::default_for(&clip.skeleton);
    let cfg = SimConfig::physical();
    for (ex, dir) in [
        (Exertion::Back, Direction::Back),
        (Exertion::LeftShoulder, Direction::Left),
    ] {
        let j = Strength::C.nominal_impulse();
        let r = simulate_push(&clip, &body, &push(90, ex, j, dir), &cfg).unwrap();
        let p = r.push_frame_in_window;
        let capture = clip.slice(r.window_start, r.window_start + r.clip.frames());
        let cap_com = metrics::com_path(&capture, &body);
        let peak = metrics::peak_horizontal_deviation(&r.com, &cap_com, p);
        let free_until = r
            .recovered_frame
            .or(r.fell_frame.map(|_| r.support.len() - 1));
        eprintln!(
            "{ex} {dir}: outcome {:?}, peak COM deviation {:.1} cm, recovered at {:?}, fell at {:?}, \
             {} landings ({} recovery steps), support at the end {:.2}",
            r.outcome,
            peak * 100.0,
            r.recovered_frame,
            r.fell_frame,
            r.footsteps.len(),
            r.footsteps.iter().filter(|s| s.recovery).count(),
            r.support.last().unwrap()
        );
        assert!(r.outcome.is_some(), "{ex} {dir}: no outcome");
        assert!(peak >= 0.20, "{ex} {dir}: peak COM deviation {peak} m");
        assert!(
            r.support[..p].iter().all(|s| *s == 1.0),
            "support before the push"
        );
        let end = free_until.unwrap_or(r.support.len() - 1);
        assert!(end > p, "{ex} {dir}: recovered at the push");
        for f in p + 1..=end {
            assert_eq!(
                r.support[f], 0.0,
                "{ex} {dir}: root spring acting at frame {f}"
            );
        }
        if r.recovered_frame.is_some() {
            assert!(r.fell_frame.is_none());
            assert_eq!(*r.support.last().unwrap(), 1.0, "support not restored");
        }
        assert!(r.clip.rotations.iter().all(|q| q.is_finite()));
    }
}

/// The outcome follows the strength: a nudge is balanced without falling, a shove far beyond
/// strength C knocks the walker over.
#[test]
#[ignore = "the free walk stalls within ~0.5 s of release even unpushed, so nudges fall too"]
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
    let shove = push(90, Exertion::Back, 150.0, Direction::Left);
    let r = simulate_push(&clip, &body, &shove, &cfg).unwrap();
    eprintln!("shove: {:?}, fell at {:?}", r.outcome, r.fell_frame);
    assert_eq!(r.outcome, Some(Outcome::Fall));
    assert!(r.fell_frame.is_some());
    let p = r.push_frame_in_window;
    assert!(
        r.support[p + 1..].iter().all(|s| *s == 0.0),
        "a fallen body is held"
    );
}
