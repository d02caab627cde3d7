//! The nominal future of streamed poses on real steady walks (CMU, 120 Hz): repeating the last
//! gait cycle ([`recoil::engine::nominal`]) guesses where the body will be 0.5 s later better
//! than constant velocities do, and within a few centimetres.

use recoil::engine::{nominal, predict};
use recoil::mocap::manifest::{ClipEntry, Manifest};
use recoil::mocap::{Clip, kinematics};
use recoil::physics::body::BodyModel;

const WALKS: [&str; 5] = [
    "cmu/walk/02_01.bvh",
    "cmu/walk/07_03.bvh",
    "cmu/walk/07_06.bvh",
    "cmu/walk/08_03.bvh",
    "cmu/walk/12_01.bvh",
];

fn load(rel: &str) -> Clip {
    let m = Manifest {
        root: recoil::mocap::data_dir(),
        clips: vec![ClipEntry {
            path: rel.into(),
            skip_frames: Some(1),
            scale: Some(0.01),
            ..Default::default()
        }],
        ..Default::default()
    };
    let mut clip = recoil::mocap::bvh::read_file(m.resolve(&m.clips[0])).unwrap();
    clip.apply(&m.load_options(&m.clips[0]));
    clip
}

fn com(body: &BodyModel, clip: &Clip, f: usize) -> glam::Vec3 {
    let g = kinematics::forward_kinematics(&clip.slice(f, f + 1));
    body.com(g.frame_positions(0), g.frame_orientations(0))
}

#[test]
fn repeating_the_last_cycle_predicts_a_steady_walk() {
    let (mut periodic, mut velocity, mut n, mut found) = (0.0, 0.0, 0, 0);
    for rel in WALKS {
        let clip = load(rel);
        let body = BodyModel::default_for(&clip.skeleton);
        let dt = clip.frame_time;
        let k = (0.5 / dt).round() as usize;
        // Pushes every 0.2 s from 1.4 s in (a cycle of history), 2 s of history at most.
        let mut p = (1.4 / dt) as usize;
        while p + k < clip.frames() {
            let h = clip.slice(p.saturating_sub((2.0 / dt) as usize), p + 1);
            let last = h.frames() - 1;
            let truth = com(&body, &clip, p + k);
            let constant = predict::extrapolate(&h, k, 0.3);
            velocity += (com(&body, &constant, last + k) - truth)
                .with_y(0.0)
                .length();
            let repeated = nominal::find_period(&h, last).map(|lag| {
                found += 1;
                nominal::periodic(&h, last, k, lag, nominal::cycle_turn(&h, last, lag))
            });
            let guess = repeated.as_ref().unwrap_or(&constant);
            periodic += (com(&body, guess, last + k) - truth).with_y(0.0).length();
            n += 1;
            p += (0.2 / dt) as usize;
        }
    }
    let (periodic, velocity) = (periodic / n as f32, velocity / n as f32);
    eprintln!(
        "{n} pushes, a cycle found for {found}: COM 0.5 s later off by {:.1} cm repeating the \
         cycle, {:.1} cm at constant velocities",
        periodic * 100.0,
        velocity * 100.0
    );
    assert!(
        found * 10 >= n * 9,
        "a cycle in {found} of {n} steady walks"
    );
    assert!(periodic < 0.05, "{periodic} m");
    assert!(periodic < velocity / 2.0, "{periodic} m vs {velocity} m");
}
