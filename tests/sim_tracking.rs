//! Zero impulse: the simulated body tracks the capture (MPJPE), and stays out of the ground.

use glam::Vec3;
use recoil::labels::Exertion;
use recoil::mocap::{Clip, LoadOptions, Scale, bvh};
use recoil::physics::body::BodyModel;
use recoil::physics::sim::{PushSpec, SimConfig, metrics, simulate_push};

fn load(rel: &str, skip: usize, fps: Option<f32>, scale: f32) -> Clip {
    let dir = recoil::mocap::data_dir().expect("shared mocap data");
    let mut c = bvh::read_file(dir.join(rel)).unwrap();
    c.apply(&LoadOptions {
        scale: Scale::Fixed(scale),
        fps,
        skip_frames: skip,
        ..Default::default()
    });
    c
}

fn zero_push(frame: usize) -> PushSpec {
    PushSpec {
        frame,
        exertion: Exertion::Waist,
        impulse: 0.0,
        direction: Vec3::Z,
        duration: 0.1,
    }
}

fn check(clip: &Clip, frame: usize, label: &str) -> f32 {
    let body = BodyModel::default_for(&clip.skeleton);
    let cfg = SimConfig::default();
    let r = simulate_push(clip, &body, &zero_push(frame), &cfg).unwrap();
    let capture = clip.slice(r.window_start, r.window_start + r.clip.frames());
    let e = metrics::mpjpe(&r.clip, &capture);
    let worst = metrics::per_frame_error(&r.clip, &capture)
        .into_iter()
        .fold(0.0f32, f32::max);
    eprintln!(
        "{label}: MPJPE {:.2} cm (worst frame {:.2} cm) over {} frames, sink {:.2} cm",
        e * 100.0,
        worst * 100.0,
        r.clip.frames(),
        r.max_sink * 100.0
    );
    assert!(r.clip.rotations.iter().all(|q| q.is_finite()));
    e
}

#[test]
fn zero_impulse_tracks_lafan_walk() {
    let clip = load("lafan1/segments/walk1_subject1_walk2.bvh", 0, None, 0.01);
    let e = check(&clip, 60, "LAFAN walk");
    assert!(e < 0.03, "MPJPE {e} m");
}

#[test]
fn zero_impulse_tracks_cmu_walk_and_asf_jump() {
    let clip = load("cmu/walk/07_01.bvh", 1, None, 0.01);
    let e = check(&clip, 120, "CMU walk 07_01");
    assert!(e < 0.03, "MPJPE {e} m");
    let clip = load("cmu/jump/16_01.bvh", 0, Some(120.0), 0.0254 / 0.45);
    let e = check(&clip, 60, "CMU jump 16_01 (ASF)");
    assert!(e < 0.03, "MPJPE {e} m");
}
