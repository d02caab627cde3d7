//! Development aid (ignored): prints the course of one push frame by frame.
//! RECOIL_TUNE="clip=...,frame=90,impulse=9,dir=back,ex=back"

use glam::Vec3;
use recoil::labels::{Direction, Exertion};
use recoil::mocap::names::{self, Role, Side};
use recoil::mocap::{LoadOptions, Scale, bvh, kinematics};
use recoil::physics::body::BodyModel;
use recoil::physics::sim::{PushSpec, SimConfig, metrics, simulate_push};

#[test]
#[ignore]
fn trace() {
    let spec = std::env::var("RECOIL_TUNE").unwrap_or_default();
    let mut kv = std::collections::HashMap::new();
    for p in spec.split(',').filter(|p| !p.is_empty()) {
        let (k, v) = p.split_once('=').unwrap();
        kv.insert(k.to_string(), v.to_string());
    }
    let get = |k: &str, d: &str| kv.get(k).cloned().unwrap_or(d.to_string());
    let dir = recoil::mocap::data_dir().unwrap();
    let mut clip =
        bvh::read_file(dir.join(get("clip", "lafan1/segments/walk1_subject1_walk2.bvh"))).unwrap();
    clip.apply(&LoadOptions {
        scale: Scale::Fixed(get("scale", "0.01").parse().unwrap()),
        fps: None,
        skip_frames: get("skip", "0").parse().unwrap(),
        ..Default::default()
    });
    let body = BodyModel::default_for(&clip.skeleton);
    let mut cfg = SimConfig::free_body();
    let off = kv.contains_key("off");
    let b = cfg.balance.as_mut().unwrap();
    for (k, v) in &kv {
        let x: f32 = v.parse().unwrap_or(0.0);
        match k.as_str() {
            "placement_gain" => b.placement_gain = x,
            "max_swing" => b.max_swing = x,
            "ankle_gain" => b.ankle_gain = x,
            "min_free" => b.min_free = x,
            "stance_omega" => b.stance_omega = x,
            "leg_force" => b.leg_force = x,
            "foot_world" => b.foot_world = x,
            "com_damping" => b.com_damping = x,
            "recover_dv" => b.recover_dv = x,
            "recover_cp" => b.recover_cp = x,
            _ => {}
        }
    }
    for (k, v) in &kv {
        let x: f32 = v.parse().unwrap_or(0.0);
        match k.as_str() {
            "heel" => cfg.heel = x,
            "friction" => cfg.friction = x,
            "torque_scale" => cfg.gains.torque_scale = x,
            "omega" => cfg.gains.omega = x,
            "max_ankle" => cfg.balance.as_mut().unwrap().max_ankle = x,
            _ => {}
        }
    }
    if off {
        cfg.balance = None;
    }
    let push = PushSpec {
        frame: get("frame", "90").parse().unwrap(),
        exertion: Exertion::parse(&get("ex", "back")).unwrap(),
        impulse: get("impulse", "9").parse().unwrap(),
        direction: Direction::parse(&get("dir", "back")).unwrap().unit_force(),
        duration: 0.1,
    };
    let r = simulate_push(&clip, &body, &push, &cfg).unwrap();
    let capture = clip.slice(r.window_start, r.window_start + r.clip.frames());
    let cap_com = metrics::com_path(&capture, &body);
    let sp = kinematics::forward_kinematics(&r.clip);
    let cp = kinematics::forward_kinematics(&capture);
    let neck = names::find(&clip.skeleton, Role::Neck, Side::Center).unwrap();
    let feet =
        [Side::Left, Side::Right].map(|s| names::find(&clip.skeleton, Role::Foot, s).unwrap());
    let toes =
        [Side::Left, Side::Right].map(|s| names::find(&clip.skeleton, Role::Toe, s).unwrap());
    let pitch = |p: &kinematics::GlobalPoses, f: usize, i: usize| {
        let d = (p.position(f, toes[i]) - p.position(f, feet[i])).normalize();
        d.y.asin().to_degrees()
    };
    eprintln!("max sink {:.3}", r.max_sink);
    let tilt = |p: &kinematics::GlobalPoses, f| {
        let d = (p.position(f, neck) - p.position(f, 0)).normalize();
        d.y.acos().to_degrees()
    };
    let pf = r.push_frame_in_window;
    eprintln!(
        "outcome {:?} recovered {:?} fell {:?} push frame {pf}",
        r.outcome, r.recovered_frame, r.fell_frame
    );
    for s in &r.footsteps {
        eprintln!(
            "  step t {:.2} side {} shift {:.2} recovery {}",
            s.time, s.side, s.shift, s.recovery
        );
    }
    for f in (pf.saturating_sub(3)..r.clip.frames()).step_by(2) {
        let d = r.com[f] - cap_com[f];
        let fy = |p: &kinematics::GlobalPoses| feet.map(|j| p.position(f, j).y - r.ground_y);
        let (sf, cf) = (fy(&sp), fy(&cp));
        eprintln!(
            "f {f:3} gap {:.3} sup {:.2} pelvis {:.2}/{:.2} tilt {:4.0}/{:4.0} dev {:5.2} {:5.2} {:5.2} feet {:.2} {:.2} / {:.2} {:.2} dv {:.2} pitch {:4.0} {:4.0} / {:4.0} {:4.0}",
            r.joint_gap[f],
            r.support[f],
            sp.position(f, 0).y - r.ground_y,
            cp.position(f, 0).y - r.ground_y,
            tilt(&sp, f),
            tilt(&cp, f),
            d.x,
            d.y,
            d.z,
            sf[0],
            sf[1],
            cf[0],
            cf[1],
            (r.com_velocity[f] - Vec3::ZERO).length(),
            pitch(&sp, f, 0),
            pitch(&sp, f, 1),
            pitch(&cp, f, 0),
            pitch(&cp, f, 1),
        );
    }
}
