//! The project's perturbation detector on simulated pushes: a sensitive setting finds strong
//! waist pushes within the push and reads their direction; the tallies stay consistent.

use recoil::analysis::perturbation::DetectorConfig;
use recoil::labels::{Direction, Exertion, Strength};
use recoil::mocap::{Clip, LoadOptions, Scale, bvh};
use recoil::physics::body::BodyModel;
use recoil::physics::sim::evaluate::{self, HIT_TOLERANCE};
use recoil::physics::sim::{PushSpec, SimConfig, simulate_push};

fn load(rel: &str) -> Clip {
    let dir = recoil::mocap::data_dir().expect("shared mocap data");
    let mut c = bvh::read_file(dir.join(rel)).unwrap();
    c.apply(&LoadOptions {
        scale: Scale::Fixed(0.01),
        fps: None,
        skip_frames: 0,
        ..Default::default()
    });
    c
}

#[test]
fn detector_finds_strong_simulated_pushes() {
    let clip = load("lafan1/segments/walk1_subject1_walk2.bvh");
    let body = BodyModel::default_for(&clip.skeleton);
    let cfg = SimConfig::default();
    let mut outcomes = Vec::new();
    for (i, d) in Direction::ALL.iter().enumerate() {
        let push = PushSpec {
            frame: 60 + 30 * i,
            exertion: Exertion::Waist,
            impulse: Strength::C.nominal_impulse(),
            direction: d.unit_force(),
            duration: 0.1,
        };
        let r = simulate_push(&clip, &body, &push, &cfg).unwrap();
        let label = (*d, Strength::C);
        let pf = r.push_frame_in_window;
        let o = evaluate::detect(&r.clip, &body, pf, label, 3);
        let sensitive = DetectorConfig {
            min_accel: 1.0,
            min_score: 4.0,
            ..DetectorConfig::default()
        };
        let os = evaluate::detect_with(&r.clip, &body, (&sensitive, None), pf, label, 3);
        eprintln!(
            "{d}: label frame {pf}, default {:?}, sensitive {:?}",
            o.detected, os.detected
        );
        outcomes.push(os);
    }
    let s = evaluate::summarise(&outcomes);
    eprintln!("{}", s.to_markdown());
    assert_eq!(s.total, 4);
    // Every C push (40 N·s, Δv 0.57 m/s) is found within the push by the sensitive detector,
    // with the labelled direction.
    assert_eq!(s.hits_during, 4, "{s:?}");
    let diagonal: usize = (0..4).map(|k| s.direction[k][k]).sum();
    assert_eq!(diagonal, 4, "directions: {:?}", s.direction);
    assert!(s.hits <= s.hits_during && s.hits_during <= s.detected);
    assert!(
        outcomes
            .iter()
            .filter(|o| o.hit())
            .all(|o| { o.detected.unwrap().0.abs_diff(o.label_frame) <= HIT_TOLERANCE })
    );
}
