//! Every kind of bad input ends its call with INVALID_ARGUMENT and a reason naming the problem,
//! and nothing a client sends (including random garbage) takes the server down.

use rand::{Rng, SeedableRng};
use recoil::server::client::{self, RecoilClient, SessionClient, pose_of};
use recoil::server::config::Config;
use recoil::server::proto as pb;
use recoil::server::proto::client_message::Msg as In;
use recoil::server::proto::perturb::Target;
use recoil::server::testing::{TestServer, small_index};
use tonic::Code;

struct Fixture {
    server: TestServer,
    client: RecoilClient,
    topology: String,
    good_pose: pb::Pose,
    clip_id: i64,
}

async fn fixture() -> Fixture {
    let server = TestServer::start(small_index().await.unwrap(), Config::default())
        .await
        .unwrap();
    let client = client::connect(&server.url()).await.unwrap();
    let index = server.index.load();
    let rec = &index.clips[0];
    Fixture {
        topology: rec.topology.clone(),
        good_pose: pose_of(&rec.clip, 10, 1.0),
        clip_id: rec.id,
        client,
        server,
    }
}

/// A pose's rotations as `Pose.rotation_xyzw`.
fn packed(p: &pb::Pose) -> Vec<f32> {
    p.rotations
        .iter()
        .flat_map(|q| [q.x, q.y, q.z, q.w])
        .collect()
}

fn open(topology: &str) -> pb::Open {
    pb::Open {
        topology: topology.into(),
        mass: 70.0,
        height: 1.75,
        pacing: pb::Pacing::AsFastAsPossible as i32,
        skeleton: None,
        ..Default::default()
    }
}

fn push(target: Option<Target>, force: [f32; 3], frame: i32, duration: f32) -> In {
    In::Perturb(pb::Perturb {
        event_id: 1,
        target,
        force: Some(pb::Vec3 {
            x: force[0],
            y: force[1],
            z: force[2],
        }),
        frame,
        duration,
        intended_path: Vec::new(),
    })
}

/// A good push carrying an intended path of (time, root position) points.
fn with_path(points: &[(f32, [f32; 3])]) -> In {
    let mut m = push(back(), [0.0, 0.0, 100.0], pb::ForceFrame::World as i32, 0.1);
    if let In::Perturb(p) = &mut m {
        p.intended_path = points
            .iter()
            .map(|&(time, [x, y, z])| pb::PathPoint {
                time,
                position: Some(pb::Vec3 { x, y, z }),
            })
            .collect();
    }
    m
}

fn back() -> Option<Target> {
    Some(Target::Exertion(pb::Exertion::Back as i32))
}

/// Sends `open` (when given) then `msgs` and returns the status the stream ends with.
async fn status_of(f: &mut Fixture, open: Option<pb::Open>, msgs: Vec<In>) -> tonic::Status {
    let mut s = SessionClient::start(&mut f.client).await.unwrap();
    if let Some(o) = open {
        s.send(In::Open(o)).await;
    }
    for m in msgs {
        s.send(m).await;
    }
    loop {
        match s.next().await {
            Ok(Some(_)) => continue,
            Ok(None) => panic!("stream ended with OK"),
            Err(status) => return status,
        }
    }
}

async fn expect(f: &mut Fixture, open: Option<pb::Open>, msgs: Vec<In>, code: Code, reason: &str) {
    let st = status_of(f, open, msgs).await;
    assert_eq!(st.code(), code, "{st:?}");
    assert!(
        st.message().contains(reason),
        "reason {:?} should mention {reason:?}",
        st.message()
    );
}

#[tokio::test]
async fn bad_open_messages_are_rejected() {
    let mut f = fixture().await;
    let t = f.topology.clone();
    let pose = In::Pose(f.good_pose.clone());
    expect(
        &mut f,
        None,
        vec![pose],
        Code::InvalidArgument,
        "first message must be open",
    )
    .await;
    for (mass, height, reason) in [
        (f32::NAN, 1.7, "open.mass"),
        (5.0, 1.7, "open.mass"),
        (1e9, 1.7, "open.mass"),
        (70.0, f32::INFINITY, "open.height"),
        (70.0, 9.0, "open.height"),
        (70.0, -1.0, "open.height"),
    ] {
        let o = pb::Open {
            mass,
            height,
            ..open(&t)
        };
        expect(&mut f, Some(o), vec![], Code::InvalidArgument, reason).await;
    }
    expect(
        &mut f,
        Some(open("no-such-kind")),
        vec![],
        Code::NotFound,
        "open.topology",
    )
    .await;
    let o = pb::Open {
        pose_encoding: 9,
        ..open(&t)
    };
    expect(
        &mut f,
        Some(o),
        vec![],
        Code::InvalidArgument,
        "open.pose_encoding = 9 is not a PoseEncoding",
    )
    .await;
    let again = In::Open(open(&t));
    expect(
        &mut f,
        Some(open(&t)),
        vec![again],
        Code::InvalidArgument,
        "open sent twice",
    )
    .await;
}

#[tokio::test]
async fn bad_poses_are_rejected() {
    let mut f = fixture().await;
    let t = f.topology.clone();
    let good = f.good_pose.clone();
    let with = |edit: &dyn Fn(&mut pb::Pose)| {
        let mut p = good.clone();
        edit(&mut p);
        In::Pose(p)
    };
    let cases: Vec<(In, &str)> = vec![
        (
            with(&|p| {
                p.rotations.pop();
            }),
            "rotations, the skeleton has",
        ),
        (
            with(&|p| {
                p.rotations.push(pb::Quat {
                    w: 1.0,
                    ..Default::default()
                })
            }),
            "rotations, the skeleton has",
        ),
        (with(&|p| p.root = None), "pose.root is missing"),
        (
            with(&|p| p.root.as_mut().unwrap().x = f32::NAN),
            "pose.root is not finite",
        ),
        (
            with(&|p| p.root.as_mut().unwrap().y = f32::INFINITY),
            "pose.root is not finite",
        ),
        (with(&|p| p.root.as_mut().unwrap().z = 1e7), "beyond"),
        (with(&|p| p.time = f64::NAN), "pose.time is not finite"),
        (
            with(&|p| p.rotations[3].w = f32::NAN),
            "pose.rotations[3] is not finite",
        ),
        (
            with(&|p| {
                p.rotations[2] = pb::Quat {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 2.0,
                }
            }),
            "pose.rotations[2] has norm 2",
        ),
        (
            with(&|p| p.rotations[0] = pb::Quat::default()),
            "pose.rotations[0] has norm 0",
        ),
        // The packed form: its length, its values, and never both forms at once.
        (
            with(&|p| p.rotation_xyzw = vec![0.0, 0.0, 0.0, 1.0]),
            "pose sets both rotations and rotation_xyzw",
        ),
        (
            with(&|p| {
                p.rotation_xyzw = packed(p);
                p.rotation_xyzw.pop();
                p.rotations.clear();
            }),
            "floats, the skeleton's",
        ),
        (
            with(&|p| {
                p.rotation_xyzw = packed(p);
                p.rotation_xyzw[4 * 5 + 1] = f32::NAN;
                p.rotations.clear();
            }),
            "pose.rotation_xyzw[20..24] (joint 5) is not finite",
        ),
        (
            with(&|p| {
                p.rotation_xyzw = packed(p);
                p.rotation_xyzw[4 * 2 + 3] *= 3.0;
                p.rotations.clear();
            }),
            "pose.rotation_xyzw[8..12] (joint 2) has norm",
        ),
    ];
    for (m, reason) in cases {
        expect(
            &mut f,
            Some(open(&t)),
            vec![m],
            Code::InvalidArgument,
            reason,
        )
        .await;
    }
    let later = In::Pose(pb::Pose {
        time: 2.0,
        ..good.clone()
    });
    let earlier = In::Pose(pb::Pose {
        time: 1.5,
        ..good.clone()
    });
    expect(
        &mut f,
        Some(open(&t)),
        vec![later.clone(), earlier],
        Code::InvalidArgument,
        "timestamps must increase",
    )
    .await;
    let same = In::Pose(pb::Pose {
        time: 2.0,
        ..good.clone()
    });
    expect(
        &mut f,
        Some(open(&t)),
        vec![later, same],
        Code::InvalidArgument,
        "not after",
    )
    .await;
    let mut s = SessionClient::start(&mut f.client).await.unwrap();
    s.send(In::Open(open(&t))).await;
    s.send_raw(pb::ClientMessage { msg: None }).await;
    let st = loop {
        match s.next().await {
            Ok(Some(_)) => continue,
            Ok(None) => panic!("ended with OK"),
            Err(st) => break st,
        }
    };
    assert_eq!(st.code(), Code::InvalidArgument);
    assert!(st.message().contains("empty client message"), "{st:?}");
}

#[tokio::test]
async fn bad_perturbations_and_playheads_are_rejected() {
    let mut f = fixture().await;
    let t = f.topology.clone();
    let pose = In::Pose(f.good_pose.clone());
    let world = pb::ForceFrame::World as i32;
    let cases: Vec<(In, &str)> = vec![
        (
            push(None, [0.0, 0.0, 100.0], world, 0.1),
            "perturb.target is missing",
        ),
        (
            push(Some(Target::Exertion(0)), [0.0, 0.0, 100.0], world, 0.1),
            "not a known exertion",
        ),
        (
            push(Some(Target::Exertion(42)), [0.0, 0.0, 100.0], world, 0.1),
            "not a known exertion",
        ),
        (
            push(
                Some(Target::Joint("tail".into())),
                [0.0, 0.0, 100.0],
                world,
                0.1,
            ),
            "\"tail\" is not a joint",
        ),
        (
            push(
                Some(Target::Joint("head".into())),
                [0.0, 0.0, 100.0],
                world,
                0.1,
            ),
            "not an exertion joint",
        ),
        (
            push(back(), [f32::NAN, 0.0, 100.0], world, 0.1),
            "perturb.force is not finite",
        ),
        (
            push(back(), [0.0, f32::NEG_INFINITY, 0.0], world, 0.1),
            "perturb.force is not finite",
        ),
        (
            push(back(), [0.0, 0.0, 0.0], world, 0.1),
            "perturb.force is zero",
        ),
        (push(back(), [0.0, 0.0, 1e6], world, 0.1), "exceeds 400 N·s"),
        (
            push(back(), [0.0, 0.0, 100.0], world, 0.0),
            "perturb.duration",
        ),
        (
            push(back(), [0.0, 0.0, 100.0], world, 5.0),
            "perturb.duration",
        ),
        (
            push(back(), [0.0, 0.0, 100.0], world, f32::NAN),
            "perturb.duration",
        ),
        (push(back(), [0.0, 0.0, 100.0], 9, 0.1), "perturb.frame 9"),
        (
            with_path(&[(0.1, [0.0, 0.9, 0.1]), (0.1, [0.0, 0.9, 0.2])]),
            "perturb.intended_path[1].time = 0.1 s must be after 0.1 s",
        ),
        (
            with_path(&[(0.0, [0.0, 0.9, 0.1])]),
            "perturb.intended_path[0].time = 0 s must be after 0 s",
        ),
        (
            with_path(&[(0.1, [f32::NAN, 0.9, 0.1])]),
            "perturb.intended_path[0].position is not finite",
        ),
        (
            with_path(&[(0.1, [0.0, 0.9, 0.1]), (0.2, [0.0, 0.9, 50.0])]),
            "perturb.intended_path[1] is 499.0 m/s from the point before, faster than 15 m/s",
        ),
        (
            with_path(&vec![(0.1, [0.0, 0.9, 0.1]); 65]),
            "perturb.intended_path has 65 points, more than 64",
        ),
    ];
    for (m, reason) in cases {
        expect(
            &mut f,
            Some(open(&t)),
            vec![pose.clone(), m],
            Code::InvalidArgument,
            reason,
        )
        .await;
    }
    let good_push = push(back(), [0.0, 0.0, 100.0], world, 0.1);
    expect(
        &mut f,
        Some(open(&t)),
        vec![good_push],
        Code::InvalidArgument,
        "before any pose or playhead",
    )
    .await;
    let id = f.clip_id;
    for (playhead, reason) in [
        (
            pb::Playhead {
                clip_id: 999,
                time: 0.0,
                frame_rate: 0.0,
            },
            "playhead.clip_id 999",
        ),
        (
            pb::Playhead {
                clip_id: id,
                time: -1.0,
                frame_rate: 0.0,
            },
            "playhead.time",
        ),
        (
            pb::Playhead {
                clip_id: id,
                time: 1e9,
                frame_rate: 0.0,
            },
            "playhead.time",
        ),
        (
            pb::Playhead {
                clip_id: id,
                time: f64::NAN,
                frame_rate: 0.0,
            },
            "playhead.time",
        ),
        (
            pb::Playhead {
                clip_id: id,
                time: 0.0,
                frame_rate: 500.0,
            },
            "playhead.frame_rate 500",
        ),
        (
            pb::Playhead {
                clip_id: id,
                time: 0.0,
                frame_rate: f64::NAN,
            },
            "playhead.frame_rate",
        ),
    ] {
        expect(
            &mut f,
            Some(open(&t)),
            vec![In::Playhead(playhead)],
            Code::InvalidArgument,
            reason,
        )
        .await;
    }
}

#[tokio::test]
async fn bad_unary_requests_are_rejected() {
    let mut f = fixture().await;
    let e = f
        .client
        .list_clips(pb::ListClipsRequest {
            topology: String::new(),
            motion: 17,
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().contains("motion 17"), "{e:?}");
    for (start, end) in [(-1.0, 0.0), (2.0, 1.0), (f64::NAN, 0.0), (0.0, 1e9)] {
        let req = pb::StreamClipRequest {
            clip_id: f.clip_id,
            start,
            end,
            pacing: 0,
            ..Default::default()
        };
        let e = f.client.stream_clip(req).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{start}..{end}: {e:?}");
        assert!(e.message().contains("start"), "{e:?}");
    }
    let req = pb::StreamClipRequest {
        clip_id: 12345,
        ..Default::default()
    };
    assert_eq!(
        f.client.stream_clip(req).await.unwrap_err().code(),
        Code::NotFound
    );
}

/// Random messages (bounded: 150 sessions of up to 8 messages) never crash the server; every
/// stream ends with a status, and a good session still works afterwards.
#[tokio::test]
async fn random_garbage_does_not_crash_the_server() {
    let mut f = fixture().await;
    let t = f.topology.clone();
    let joints = f.good_pose.rotations.len();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let wild = move |rng: &mut rand_chacha::ChaCha8Rng| -> f32 {
        match rng.random_range(0..6) {
            0 => f32::NAN,
            1 => f32::INFINITY,
            2 => rng.random_range(-1e9..1e9),
            3 => 0.0,
            _ => rng.random_range(-2.0..2.0),
        }
    };
    for _ in 0..150 {
        let mut msgs = Vec::new();
        for _ in 0..rng.random_range(1..8) {
            let m = match rng.random_range(0..4) {
                0 => In::Pose(pb::Pose {
                    time: wild(&mut rng) as f64,
                    root: Some(pb::Vec3 {
                        x: wild(&mut rng),
                        y: wild(&mut rng),
                        z: wild(&mut rng),
                    }),
                    rotations: (0..rng.random_range(joints - 1..joints + 2))
                        .map(|_| pb::Quat {
                            x: wild(&mut rng),
                            y: wild(&mut rng),
                            z: wild(&mut rng),
                            w: wild(&mut rng),
                        })
                        .collect(),
                    ..Default::default()
                }),
                1 => In::Playhead(pb::Playhead {
                    clip_id: rng.random_range(-2..5),
                    time: wild(&mut rng) as f64,
                    frame_rate: wild(&mut rng) as f64,
                }),
                2 => push(
                    Some(Target::Exertion(rng.random_range(-1..6))),
                    [wild(&mut rng), wild(&mut rng), wild(&mut rng)],
                    rng.random_range(-1..4),
                    wild(&mut rng),
                ),
                _ => In::Open(pb::Open {
                    topology: t.clone(),
                    mass: wild(&mut rng),
                    height: wild(&mut rng),
                    pacing: rng.random_range(-1..4),
                    skeleton: None,
                    ..Default::default()
                }),
            };
            msgs.push(m);
        }
        let s = SessionClient::start(&mut f.client).await.unwrap();
        let o = pb::Open {
            mass: wild(&mut rng).abs(),
            ..open(&t)
        };
        s.send(In::Open(o)).await;
        for m in msgs {
            s.send(m).await;
        }
        drop(s.close());
    }
    // Still serving: a good session gets its reaction.
    let (mut s, _) = SessionClient::open(&mut f.client, open(&t)).await.unwrap();
    s.send(In::Pose(f.good_pose.clone())).await;
    s.send(push(
        back(),
        [0.0, 0.0, 100.0],
        pb::ForceFrame::World as i32,
        0.1,
    ))
    .await;
    assert!(!s.reaction(1).await.unwrap().continuation.is_empty());
    drop(f.server);
}
