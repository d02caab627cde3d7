//! Frame conventions end to end, client to reply: a real server on 127.0.0.1:0, a tonic client
//! streaming a CMU walk placed in its own scene (turned 100° and moved), pushes given in the
//! client's world and in the heading frame. The continuation must move the body along the force
//! in the client's world: pushed from behind it goes forward, from its right to its left, and
//! so on; `Retrieval.score` is eq. 8's S in [−1, 1] with the extra costs apart.

use glam::{Quat, Vec3};
use recoil::engine::response::com_path;
use recoil::mocap::{Clip, kinematics};
use recoil::physics::body::BodyModel;
use recoil::server::client::{self, SessionClient};
use recoil::server::config::Config;
use recoil::server::proto as pb;
use recoil::server::proto::client_message::Msg as In;
use recoil::server::testing::{TestServer, small_index};

/// The client's scene: the capture turned about +Y and moved.
fn scene(clip: &Clip) -> Clip {
    let (turn, shift) = (
        Quat::from_rotation_y(100f32.to_radians()),
        Vec3::new(5.0, 0.0, -3.0),
    );
    let mut out = clip.clone();
    let j = clip.joints();
    for f in 0..clip.frames() {
        out.root_translation[f] = turn * clip.root_translation[f] + shift;
        out.rotations[f * j] = turn * clip.rotations[f * j];
    }
    out
}

/// Opening a session of a database kind, 70 kg and 1.78 m, replies as fast as possible.
fn adult(topology: &str) -> pb::Open {
    pb::Open {
        topology: topology.into(),
        mass: 70.0,
        height: 1.78,
        pacing: pb::Pacing::AsFastAsPossible as i32,
        ..Default::default()
    }
}

/// Forward (from the hips, the heading convention) and left (up × forward) at frame `f`.
fn forward_left(clip: &Clip, f: usize) -> (Vec3, Vec3) {
    let joint = |n: &str| clip.skeleton.index_of(n).expect("a CMU thigh");
    let pos = kinematics::frame_positions(clip, f);
    let fwd = (pos[joint("lThigh")] - pos[joint("rThigh")])
        .cross(Vec3::Y)
        .with_y(0.0)
        .normalize();
    (fwd, Vec3::Y.cross(fwd))
}

#[tokio::test]
async fn pushes_move_the_body_along_the_force_in_the_clients_world() {
    let s = TestServer::start(small_index().await.unwrap(), Config::default())
        .await
        .unwrap();
    let mut c = client::connect(&s.url()).await.unwrap();
    let index = s.index.load();
    let rec = &index.clips[0];
    assert_eq!(rec.name, "02_01", "the walk");
    let walk = scene(&rec.clip);
    let open = adult(&rec.topology);
    let (mut session, _) = SessionClient::open(&mut c, open).await.unwrap();
    // 1.6 s of the walk at 30 poses/s; the push lands on the last.
    let dt = walk.frame_time;
    let step = (1.0 / 30.0 / dt).round() as usize;
    let p = step * 48;
    for f in (0..=p).step_by(step) {
        let pose = client::pose_of(&walk, f, f as f64 * dt as f64);
        assert!(session.send(In::Pose(pose)).await);
    }
    let (fwd, left) = forward_left(&walk, p);
    let travel = (walk.root_translation[p] - walk.root_translation[p - 30]).with_y(0.0);
    assert!(
        fwd.dot(travel.normalize()) > 0.8,
        "the walker faces its way"
    );
    let body = BodyModel::default_for(&walk.skeleton);
    // From behind (+Z heading = forward), in front, the right (+X = its left) and the left.
    let cases = [
        ("behind", Vec3::Z),
        ("in front", Vec3::NEG_Z),
        ("the right", Vec3::X),
        ("the left", Vec3::NEG_X),
    ];
    let mut id = 0;
    for (from, heading_dir) in cases {
        let world_dir = left * heading_dir.x + fwd * heading_dir.z;
        for (frame, dir) in [
            (pb::ForceFrame::Heading, heading_dir),
            (pb::ForceFrame::World, world_dir),
        ] {
            id += 1;
            let f = dir * 200.0;
            session
                .send(client::perturb(
                    id,
                    pb::Exertion::Back,
                    f.to_array(),
                    frame,
                    0.1,
                ))
                .await;
            let r = session.reaction(id).await.unwrap();
            let q = r.retrieval.expect("retrieval");
            for (score, cost) in std::iter::once((q.score, q.cost))
                .chain(q.runner_ups.iter().map(|u| (u.score, u.cost)))
            {
                assert!((-1.0..=1.0).contains(&score), "S = {score}");
                assert!(cost >= 0.0, "cost = {cost}");
            }
            let cont = client::to_clip(walk.skeleton.clone(), r.frame_time, &r.continuation);
            // Frames come back at the client's rate (30 Hz), not the capture's (120 Hz).
            assert!(
                (r.frame_time - step as f32 * dt).abs() < 1e-6,
                "{}",
                r.frame_time
            );
            let k = (0.5 / r.frame_time).round() as usize;
            let (a, b) = (
                com_path(&body, &cont.slice(k, k + 1))[0],
                com_path(&body, &walk.slice(p + k * step, p + k * step + 1))[0],
            );
            let moved = (a - b).with_y(0.0);
            assert!(
                moved.dot(world_dir) > 0.03,
                "pushed from {from} ({frame:?}): the COM moved {moved} against the nominal, \
                 force {world_dir}"
            );
        }
    }
}

/// A push carrying the path the character was going to take: the continuation follows that
/// path, not the server's guess from the streamed poses (which would walk straight on).
#[tokio::test]
async fn a_push_with_an_intended_path_follows_it() {
    let s = TestServer::start(small_index().await.unwrap(), Config::default())
        .await
        .unwrap();
    let mut c = client::connect(&s.url()).await.unwrap();
    let index = s.index.load();
    let rec = &index.clips[0];
    let walk = scene(&rec.clip);
    let open = adult(&rec.topology);
    let (mut session, _) = SessionClient::open(&mut c, open).await.unwrap();
    let dt = walk.frame_time;
    let step = (1.0 / 30.0 / dt).round() as usize;
    let p = step * 48;
    for f in (0..=p).step_by(step) {
        assert!(
            session
                .send(In::Pose(client::pose_of(&walk, f, f as f64 * dt as f64)))
                .await
        );
    }
    // The plan: turn left and walk that way at 1 m/s, a point every 0.1 s.
    let (_, left) = forward_left(&walk, p);
    let now = walk.root_translation[p];
    let planned = |t: f32| now + left * t;
    let path: Vec<pb::PathPoint> = (1..=16)
        .map(|k| k as f32 * 0.1)
        .map(|t| pb::PathPoint {
            time: t,
            position: Some(recoil::server::convert::pb_vec3(planned(t))),
        })
        .collect();
    let mut root_at_1s = Vec::new();
    for (id, path) in [(1, Vec::new()), (2, path)] {
        // A light push from behind (5 N·s), so the path, not the push, decides.
        let mut m = client::perturb(
            id,
            pb::Exertion::Back,
            [0.0, 0.0, 50.0],
            pb::ForceFrame::Heading,
            0.1,
        );
        if let In::Perturb(q) = &mut m {
            q.intended_path = path;
        }
        session.send(m).await;
        let r = session.reaction(id).await.unwrap();
        let cont = client::to_clip(walk.skeleton.clone(), r.frame_time, &r.continuation);
        let k = (1.0 / r.frame_time).round() as usize;
        root_at_1s.push(cont.root_translation[k]);
    }
    let off = |r: Vec3| (r - planned(1.0)).with_y(0.0).length();
    eprintln!(
        "root 1 s after the push, from the plan: {:.2} m with the path, {:.2} m without",
        off(root_at_1s[1]),
        off(root_at_1s[0])
    );
    assert!(
        off(root_at_1s[1]) < 0.25,
        "with the path the root is {:.2} m from the plan after 1 s",
        off(root_at_1s[1])
    );
    assert!(
        off(root_at_1s[0]) > 0.6,
        "without it the server guessed straight on ({:.2} m from the plan)",
        off(root_at_1s[0])
    );
}
