//! A client that brings its own skeleton — one the database does not hold (Animated Drawings:
//! 27 joints, Z-up inches in the file, a child's body) — over a real server on 127.0.0.1:0:
//! ResolveSkeleton maps it, a session streams its walk and is pushed from four directions, and
//! the reply comes back in the client's skeleton, joined to its motion, above the floor, moved
//! by the force.

#[path = "foundation_common.rs"]
mod common;

use glam::{Quat, Vec3};
use recoil::mocap::kinematics::{Heading, HeadingRule, pose_into};
use recoil::mocap::{Clip, Skeleton};
use recoil::server::client::{self, SessionClient, client_skeleton, pose_of};
use recoil::server::config::Config;
use recoil::server::proto as pb;
use recoil::server::proto::client_message::Msg as In;
use recoil::server::testing::{TestServer, small_index};

/// The held-out walk, loaded the way its manifest entry says (Y-up metres).
fn client_walk() -> Clip {
    let m = common::manifest();
    common::load(&m, "animdrawings/walk/walk.bvh")
}

/// Opening a session on the client's own skeleton (mass and height from its defaults).
fn own_skeleton(skel: &Skeleton) -> pb::Open {
    pb::Open {
        topology: String::new(),
        mass: 0.0,
        height: 0.0,
        pacing: pb::Pacing::AsFastAsPossible as i32,
        skeleton: Some(client_skeleton(skel)),
        ..Default::default()
    }
}

fn positions(skel: &Skeleton, p: &pb::Pose) -> Vec<Vec3> {
    let r = p.root.unwrap();
    let rot: Vec<Quat> = p
        .rotations
        .iter()
        .map(|q| Quat::from_xyzw(q.x, q.y, q.z, q.w))
        .collect();
    let n = skel.len();
    let (mut pos, mut g) = (vec![Vec3::ZERO; n], vec![Quat::IDENTITY; n]);
    pose_into(skel, Vec3::new(r.x, r.y, r.z), &rot, None, &mut pos, &mut g);
    pos
}

#[tokio::test]
async fn resolve_skeleton_maps_every_joint_of_an_unknown_family() {
    let s = TestServer::start(small_index().await.unwrap(), Config::default())
        .await
        .unwrap();
    let mut c = client::connect(&s.url()).await.unwrap();
    let walk = client_walk();
    let m = c
        .resolve_skeleton(pb::ResolveSkeletonRequest {
            skeleton: Some(client_skeleton(&walk.skeleton)),
        })
        .await
        .unwrap()
        .into_inner();
    let kind = &s.index.load().clips[0].topology;
    assert_eq!(&m.topology, kind);
    assert_eq!(m.roles.len(), walk.joints());
    assert!(m.roles.iter().all(|r| r.role != "Unknown"), "{:?}", m.roles);
    assert!(
        m.coverage >= 0.8,
        "coverage {} ({:?})",
        m.coverage,
        m.warnings
    );
    eprintln!(
        "coverage {:.2}, confidence {:.2}, {} pairs",
        m.coverage,
        m.confidence,
        m.pairs.len()
    );
    // A skeleton in inches is refused with the reason.
    let mut big = (*walk.skeleton).clone();
    big.scale(1.0 / 0.0254);
    let err = c
        .resolve_skeleton(pb::ResolveSkeletonRequest {
            skeleton: Some(client_skeleton(&big)),
        })
        .await
        .unwrap_err();
    assert_eq!(err.code(), tonic::Code::InvalidArgument);
    assert!(err.message().contains("metres"), "{}", err.message());
    s.shutdown().await.unwrap();
}

/// One push on a fresh session: (root displacement along the force relative to the clip's own
/// future 0.5 s after the push, first-frame joint distance to the last pose, worst foot depth
/// below the streamed floor).
async fn push_once(s: &TestServer, walk: &Clip, force_heading: Vec3) -> (f32, f32, f32) {
    let mut c = client::connect(&s.url()).await.unwrap();
    let open = own_skeleton(&walk.skeleton);
    let (mut session, opened) = SessionClient::open(&mut c, open).await.unwrap();
    assert_eq!(opened.joints as usize, walk.joints());
    assert!(opened.mapping.is_some());
    let skel = &walk.skeleton;
    let step = (1.0 / 30.0 / walk.frame_time).round() as usize;
    let n = 60;
    let start = straight_stretch(walk, n * step + (0.6 / walk.frame_time) as usize);
    let mut last = None;
    let mut floor = f32::MAX;
    let feet: Vec<usize> = ["LeftFoot", "RightFoot", "LeftToeBase", "RightToeBase"]
        .iter()
        .map(|n| skel.index_of(n).unwrap())
        .collect();
    for i in 0..n {
        let p = pose_of(walk, start + i * step, i as f64 / 30.0);
        let pos = positions(skel, &p);
        floor = feet.iter().map(|&j| pos[j].y).fold(floor, f32::min);
        last = Some(p.clone());
        assert!(session.send(In::Pose(p)).await);
    }
    let last = last.unwrap();
    let push_frame = start + (n - 1) * step;
    let rule = HeadingRule::for_skeleton(skel);
    let lp = positions(skel, &last);
    let (_, g) = {
        let r = last.root.unwrap();
        let rot: Vec<Quat> = last
            .rotations
            .iter()
            .map(|q| Quat::from_xyzw(q.x, q.y, q.z, q.w))
            .collect();
        let (mut pos, mut g) = (
            vec![Vec3::ZERO; skel.len()],
            vec![Quat::IDENTITY; skel.len()],
        );
        pose_into(skel, Vec3::new(r.x, r.y, r.z), &rot, None, &mut pos, &mut g);
        (pos, g)
    };
    let heading = Heading::of(&rule, &lp, &g);
    let f = force_heading * 250.0;
    session
        .send(client::perturb(
            1,
            pb::Exertion::Back,
            f.to_array(),
            pb::ForceFrame::Heading,
            0.1,
        ))
        .await;
    let r = session.reaction(1).await.unwrap();
    let cont = r.continuation;
    assert!(!cont.is_empty());
    assert!(cont.iter().all(|p| p.rotations.len() == walk.joints()));
    let dt = r.predicted.as_ref().map_or(1.0 / 30.0, |p| p.frame_time);
    // Continuation frame k is at k·dt after the push; the clip's own future at the same time.
    let k = ((0.5 / dt).round() as usize).min(cont.len() - 1);
    let own = walk.root_translation
        [(push_frame + (k as f32 * dt / walk.frame_time).round() as usize).min(walk.frames() - 1)];
    let got = cont[k].root.unwrap();
    let dir = heading.to_world_dir(force_heading);
    let along = (Vec3::new(got.x, got.y, got.z) - own).dot(Vec3::new(dir.x, 0.0, dir.z));
    let first = positions(skel, &cont[0]);
    let join = first
        .iter()
        .zip(&lp)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0, f32::max);
    let depth = cont
        .iter()
        .map(|p| {
            let pos = positions(skel, p);
            feet.iter()
                .map(|&j| floor - pos[j].y)
                .fold(f32::MIN, f32::max)
        })
        .fold(f32::MIN, f32::max);
    (along, join, depth)
}

/// First frame of the straightest stretch of `len` frames (net root displacement over path
/// length): the walk goes back and forth across its capture volume, and a push is judged
/// against where the walk itself goes, so the push lands mid-stride, not mid-turn.
fn straight_stretch(walk: &Clip, len: usize) -> usize {
    let flat = |v: Vec3| Vec3::new(v.x, 0.0, v.z);
    let r = &walk.root_translation;
    (0..walk.frames().saturating_sub(len + 1))
        .step_by(10)
        .max_by(|&a, &b| {
            let score = |s: usize| {
                let path: f32 = (s..s + len).map(|f| flat(r[f + 1] - r[f]).length()).sum();
                flat(r[s + len] - r[s]).length() / path.max(1e-6)
            };
            score(a).total_cmp(&score(b))
        })
        .unwrap_or(0)
}

#[tokio::test]
async fn a_client_skeleton_walk_pushed_from_four_directions() {
    let s = TestServer::start(small_index().await.unwrap(), Config::default())
        .await
        .unwrap();
    let walk = client_walk();
    let mut along_force = 0;
    for (name, d) in [
        ("from behind", Vec3::Z),
        ("from the front", Vec3::NEG_Z),
        ("from the right", Vec3::X),
        ("from the left", Vec3::NEG_X),
    ] {
        let (along, join, depth) = push_once(&s, &walk, d).await;
        eprintln!(
            "{name:15} root along the force {along:+.3} m, first frame {:.1} cm from the last pose, feet {:.1} cm below the floor at worst",
            join * 100.0,
            depth.max(0.0) * 100.0
        );
        assert!(
            join < 0.02,
            "{name}: first frame {join} m from the last pose"
        );
        assert!(depth < 0.02, "{name}: a foot {depth} m below the floor");
        along_force += (along > 0.0) as usize;
    }
    assert!(
        along_force >= 3,
        "{along_force} of 4 pushes moved the root along the force"
    );
    s.shutdown().await.unwrap();
}

/// A push carrying an intended path, on the client's own skeleton (a child's body, so the
/// retargeting scales): the path is carried onto the database kind with the poses, and the
/// continuation's root, back on the client's skeleton, follows it. The plan is the walk's own
/// future turned 90° about where it stands, so the server cannot have guessed it.
#[tokio::test]
async fn a_client_skeleton_push_follows_its_intended_path() {
    let s = TestServer::start(small_index().await.unwrap(), Config::default())
        .await
        .unwrap();
    let walk = client_walk();
    let dt = walk.frame_time;
    let step = (1.0 / 30.0 / dt).round() as usize;
    let n = 60;
    let start = straight_stretch(&walk, n * step + (1.7 / dt) as usize);
    let push_frame = start + (n - 1) * step;
    let now = walk.root_translation[push_frame];
    let turn = Quat::from_rotation_y(std::f32::consts::FRAC_PI_2);
    let planned = |t: f32| {
        let g = (push_frame + (t / dt).round() as usize).min(walk.frames() - 1);
        now + turn * (walk.root_translation[g] - now)
    };
    let mut off = Vec::new();
    for with_path in [false, true] {
        let mut c = client::connect(&s.url()).await.unwrap();
        let open = own_skeleton(&walk.skeleton);
        let (mut session, _) = SessionClient::open(&mut c, open).await.unwrap();
        for i in 0..n {
            let p = pose_of(&walk, start + i * step, i as f64 / 30.0);
            assert!(session.send(In::Pose(p)).await);
        }
        let mut m = client::perturb(
            1,
            pb::Exertion::Back,
            [0.0, 0.0, 50.0],
            pb::ForceFrame::Heading,
            0.1,
        );
        if let (In::Perturb(q), true) = (&mut m, with_path) {
            q.intended_path = (1..=16)
                .map(|k| k as f32 * 0.1)
                .map(|t| pb::PathPoint {
                    time: t,
                    position: Some(recoil::server::convert::pb_vec3(planned(t))),
                })
                .collect();
        }
        session.send(m).await;
        let r = session.reaction(1).await.unwrap();
        let ft = r.predicted.as_ref().map_or(1.0 / 30.0, |p| p.frame_time);
        let k = ((1.0 / ft).round() as usize).min(r.continuation.len() - 1);
        let got = r.continuation[k].root.unwrap();
        let got = Vec3::new(got.x, got.y, got.z);
        off.push((got - planned(k as f32 * ft)).with_y(0.0).length());
    }
    eprintln!(
        "root 1 s after the push, from the plan: {:.2} m with the path, {:.2} m without",
        off[1], off[0]
    );
    assert!(off[1] < 0.2, "with the path: {:.2} m from the plan", off[1]);
    assert!(off[0] > 0.4, "without it: {:.2} m from the plan", off[0]);
}
