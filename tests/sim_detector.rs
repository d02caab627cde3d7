//! The project's perturbation detector on a small bounded set of simulated pushes (physical
//! mode, as `db build-sample` makes them): strength B and C pushes from the four directions on
//! a LAFAN1 walk and run. The sensitive detector must find half of them at the push frame, more
//! than the acceleration threshold does, on the walk at least as many as the earlier
//! jump-and-cycle statistic, and read their direction.

use recoil::analysis::perturbation::{self, DetectorConfig, Statistic};
use recoil::labels::{Direction, Exertion, Strength};
use recoil::mocap::{Clip, LoadOptions, Scale, bvh};
use recoil::physics::body::BodyModel;
use recoil::physics::sim::evaluate::{self, HIT_TOLERANCE, Outcome};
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

/// The old sensitive setting (threshold on |a_xz| only), for comparison.
fn threshold_only() -> DetectorConfig {
    DetectorConfig {
        statistic: Statistic::ComAcceleration,
        min_accel: 1.0,
        min_score: 4.0,
        ..DetectorConfig::default()
    }
}

/// The sensitive setting before 2026-12-24 (jump and cycle, 8 copies), for comparison.
fn jump_and_cycle() -> DetectorConfig {
    DetectorConfig {
        statistic: Statistic::JumpAndCycle,
        cycle_copies: 8,
        ..DetectorConfig::sensitive()
    }
}

/// 16 pushes: 2 clips × 2 strengths × 4 directions, exertion points in turn; outcomes of each
/// configuration against the base clip's noise level, as `simulate-pushes` reads them.
fn outcomes(configs: &[DetectorConfig]) -> Vec<Vec<Outcome>> {
    let clips = [
        (
            "lafan1/segments/walk1_subject1_walk2.bvh",
            [60, 95, 130, 165],
        ),
        (
            "lafan1/segments/multipleActions1_subject1_run2.bvh",
            [22, 34, 46, 58],
        ),
    ];
    let cfg = SimConfig::physical();
    let mut out = vec![Vec::new(); configs.len()];
    for (path, frames) in clips {
        let clip = load(path);
        let body = BodyModel::default_for(&clip.skeleton);
        let noise: Vec<_> = configs
            .iter()
            .map(|c| perturbation::noise_level(&clip, &body, c))
            .collect();
        for (k, strength) in [Strength::B, Strength::C].into_iter().enumerate() {
            for (i, d) in Direction::ALL.iter().enumerate() {
                let push = PushSpec {
                    frame: frames[i],
                    exertion: Exertion::ALL[(i + k) % Exertion::ALL.len()],
                    impulse: strength.nominal_impulse(),
                    direction: d.unit_force(),
                    duration: 0.1,
                };
                let r = simulate_push(&clip, &body, &push, &cfg).unwrap();
                let pf = r.push_frame_in_window;
                let push_frames = (0.1 / clip.frame_time).round() as usize;
                for (j, c) in configs.iter().enumerate() {
                    let o = evaluate::detect_with(
                        &r.clip,
                        &body,
                        (c, noise[j]),
                        pf,
                        (*d, strength),
                        push_frames,
                    );
                    out[j].push(o);
                }
            }
        }
    }
    out
}

#[test]
fn sensitive_detector_finds_simulated_pushes_at_their_frame() {
    let configs = [
        DetectorConfig::sensitive(),
        threshold_only(),
        jump_and_cycle(),
    ];
    let all = outcomes(&configs);
    let (new, old, jac) = (
        evaluate::summarise(&all[0]),
        evaluate::summarise(&all[1]),
        evaluate::summarise(&all[2]),
    );
    eprintln!("sensitive: {}\n{}", new.rates_line(), new.to_markdown());
    eprintln!("threshold only: {}", old.rates_line());
    eprintln!("jump and cycle: {}", jac.rates_line());
    // The first 8 outcomes are the walk's, the last 8 the run's.
    let hits = |o: &[Outcome]| o.iter().filter(|o| o.hit()).count();
    let per_clip: Vec<[usize; 2]> = all.iter().map(|o| [hits(&o[..8]), hits(&o[8..])]).collect();
    eprintln!("hits on the walk and the run: {per_clip:?}");
    for s in [Strength::B, Strength::C] {
        let sel: Vec<Outcome> = all[0]
            .iter()
            .filter(|o| o.label_strength == s)
            .copied()
            .collect();
        eprintln!("strength {s}: {}", evaluate::summarise(&sel).rates_line());
    }
    assert_eq!(new.total, 16);
    assert!(new.hits <= new.hits_during && new.hits_during <= new.detected);
    // Measured (physical set): 8 of 16 at the push frame ±2, 7 of 8 on the walk and 1 of 8 on
    // the run; the threshold on |a_xz| alone 5 (3 + 2), jump-and-cycle 9 (6 + 3). The impulse
    // statistic wins on walks and loses on runs, as on the whole physical set (module docs of
    // `analysis::perturbation`). The floors leave a push's worth of margin.
    assert!(new.hits >= 7, "{new:?}");
    assert!(
        new.hits >= old.hits + 2,
        "sensitive {} vs threshold only {}",
        new.hits,
        old.hits
    );
    assert!(
        per_clip[0][0] >= 6 && per_clip[0][0] >= per_clip[2][0],
        "walk hits: sensitive, threshold, jump and cycle {per_clip:?}"
    );
    // A push found within it is read from the side it came from (measured: 10 of 11).
    let diagonal: usize = (0..4).map(|k| new.direction[k][k]).sum();
    assert!(
        diagonal * 10 >= new.hits_during * 8,
        "directions {:?}",
        new.direction
    );
    assert!(
        all[0]
            .iter()
            .filter(|o| o.hit())
            .all(|o| o.detected.unwrap().0.abs_diff(o.label_frame) <= HIT_TOLERANCE)
    );
}

#[test]
fn the_hold_out_split_alternates_within_each_family() {
    let m =
        recoil::mocap::manifest::Manifest::load(std::path::Path::new("config/mocap-sample.toml"))
            .unwrap();
    let held = evaluate::held_out_clips(&m);
    let walks: Vec<_> = m
        .clips
        .iter()
        .filter(|e| {
            e.path.starts_with("lafan1") && e.motion == Some(recoil::labels::MotionType::Walk)
        })
        .map(|e| held.contains(&e.path))
        .collect();
    assert_eq!(walks, [false, true, false]);
    assert!(!held.iter().any(|p| p.starts_with("animdrawings")));
    let clean = m
        .clips
        .iter()
        .filter(|e| evaluate::is_clean_gait(e))
        .count();
    assert!(clean >= 20, "{clean} clean walks and runs");
    assert!(
        m.clips
            .iter()
            .filter(|e| evaluate::is_clean_gait(e))
            .all(|e| !e.path.to_string_lossy().contains("push"))
    );
}

#[test]
fn a_childs_walk_has_a_stride_in_leg_time_like_an_adults() {
    // The detector's cycle search is scaled by √(leg/g) from the solved roles: a child's walk
    // (Animated Drawings, Z-up, inches, ~1.15 m tall) and an adult's (LAFAN1, cm) both find
    // their stride, and it spans a like number of leg-time units.
    let mut m =
        recoil::mocap::manifest::Manifest::load(std::path::Path::new("config/mocap-sample.toml"))
            .unwrap();
    m.root = recoil::mocap::data_dir();
    let cfg = DetectorConfig {
        statistic: Statistic::Cyclic,
        ..DetectorConfig::default()
    };
    let mut legs = Vec::new();
    for path in [
        "animdrawings/walk/walk.bvh",
        "lafan1/segments/walk1_subject1_walk2.bvh",
    ] {
        let e = m
            .clips
            .iter()
            .find(|e| e.path.to_string_lossy() == path)
            .expect("in the manifest");
        let mut clip = bvh::read_file(m.resolve(e)).unwrap();
        clip.apply(&m.load_options(e));
        let (mass, height) = m.subject(e);
        let body = BodyModel::new(&clip.skeleton, mass, height);
        let leg = recoil::mocap::roles::leg_length(&clip.skeleton).expect("legs");
        let (_, _, period) = perturbation::trace(&clip, &body, &cfg, None);
        let period = period.expect("a walk has a stride");
        let units = period / (leg / 9.81).sqrt();
        eprintln!("{path}: leg {leg:.2} m, stride {period:.2} s = {units:.1} leg-time units");
        assert!((2.5..6.5).contains(&units), "{path}: {units}");
        legs.push(leg);
    }
    assert!(legs[0] < 0.7 && legs[1] > 0.75, "legs {legs:?}");
}
