//! A real server on 127.0.0.1:0 and real tonic clients: listings, a clip stream, full sessions
//! (poses or playhead, push, predicted + retrieval + continuation), health and reflection.

use recoil::server::client::{self, PoseEncoding, SessionClient, pose_of};
use recoil::server::config::Config;
use recoil::server::proto as pb;
use recoil::server::proto::client_message::Msg as In;
use recoil::server::proto::server_message::Msg as Out;
use recoil::server::testing::{TestServer, small_index};

async fn server() -> TestServer {
    TestServer::start(small_index().await.expect("small index"), Config::default())
        .await
        .unwrap()
}

/// An `open` for a stored skeleton kind: body mass (kg) and height (m), 0 for the defaults.
fn open(topology: &str, mass: f32, height: f32, pacing: pb::Pacing) -> pb::Open {
    pb::Open {
        topology: topology.to_string(),
        mass,
        height,
        pacing: pacing as i32,
        skeleton: None,
        ..Default::default()
    }
}

fn angle(a: &pb::Quat, b: &pb::Quat) -> f32 {
    let d = (a.x * b.x + a.y * b.y + a.z * b.z + a.w * b.w)
        .abs()
        .min(1.0);
    2.0 * d.acos()
}

fn dist(a: &pb::Pose, b: &pb::Pose) -> f32 {
    let (a, b) = (a.root.unwrap(), b.root.unwrap());
    ((a.x - b.x).powi(2) + (a.y - b.y).powi(2) + (a.z - b.z).powi(2)).sqrt()
}

#[tokio::test]
async fn listings_match_the_index() {
    let s = server().await;
    let mut c = client::connect(&s.url()).await.unwrap();
    let kinds = c
        .list_skeleton_kinds(pb::ListSkeletonKindsRequest {})
        .await
        .unwrap()
        .into_inner()
        .kinds;
    assert_eq!(
        kinds.len(),
        1,
        "subject 02's clips share one topology: {kinds:?}"
    );
    assert_eq!(kinds[0].clips, 3);
    assert_eq!(kinds[0].events, 9);
    let skel = c
        .get_skeleton(pb::GetSkeletonRequest {
            topology: kinds[0].topology.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(skel.joints.len(), kinds[0].joints as usize);
    assert_eq!(skel.joints[0].parent, -1);
    assert!(
        skel.joints
            .iter()
            .enumerate()
            .skip(1)
            .all(|(i, j)| (j.parent as usize) < i)
    );
    assert_eq!(
        skel.exertion_joints.len(),
        4,
        "every exertion maps to a joint: {:?}",
        skel.exertion_joints
    );
    let runs = c
        .list_clips(pb::ListClipsRequest {
            topology: String::new(),
            motion: pb::MotionType::Run as i32,
        })
        .await
        .unwrap()
        .into_inner()
        .clips;
    assert_eq!(runs.len(), 1);
    assert_eq!(runs[0].name, "02_03");
    let missing = c
        .get_skeleton(pb::GetSkeletonRequest {
            topology: "nope".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(missing.code(), tonic::Code::NotFound);
}

#[tokio::test]
async fn stream_clip_sends_every_frame() {
    let s = server().await;
    let mut c = client::connect(&s.url()).await.unwrap();
    let index = s.index.load();
    let rec = &index.clips[0];
    let mut stream = c
        .stream_clip(pb::StreamClipRequest {
            clip_id: rec.id,
            start: 0.0,
            end: 0.0,
            pacing: pb::Pacing::AsFastAsPossible as i32,
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    let mut n = 0;
    while let Some(m) = stream.message().await.unwrap() {
        assert!(
            m.poses
                .iter()
                .all(|p| p.rotations.len() == rec.clip.joints())
        );
        n += m.poses.len();
    }
    assert_eq!(n, rec.clip.frames());
}

/// Poses sent packed (`Pose.rotation_xyzw`) are the same poses as Quat messages: a session
/// opened with POSE_ENCODING_PACKED gets the reaction a messages session gets, bit for bit,
/// with every reply frame packed; and a clip streamed packed is the clip.
#[tokio::test]
async fn packed_poses_get_the_same_reaction_packed() {
    let s = server().await;
    let mut c = client::connect(&s.url()).await.unwrap();
    let index = s.index.load();
    let walk = &index.clips[0];
    let step = (1.0 / 30.0 / walk.clip.frame_time).round() as usize;
    let frames: Vec<usize> = (walk.clip.frames() / 4..walk.clip.frames())
        .step_by(step)
        .take(45)
        .collect();
    let mut replies = Vec::new();
    for encoding in [PoseEncoding::Messages, PoseEncoding::Packed] {
        let open = pb::Open {
            pose_encoding: match encoding {
                PoseEncoding::Messages => pb::PoseEncoding::Unspecified as i32,
                PoseEncoding::Packed => pb::PoseEncoding::Packed as i32,
            },
            ..open(&walk.topology, 70.0, 1.78, pb::Pacing::AsFastAsPossible)
        };
        let (mut session, _) = SessionClient::open(&mut c, open).await.unwrap();
        for (i, &f) in frames.iter().enumerate() {
            let p = client::pose_encoded(&walk.clip, f, i as f64 / 30.0, encoding);
            assert!(session.send(In::Pose(p)).await);
        }
        let push = client::perturb(
            3,
            pb::Exertion::LeftShoulder,
            [0.0, 0.0, 150.0],
            pb::ForceFrame::Heading,
            0.1,
        );
        session.send(push).await;
        let r = session.reaction(3).await.unwrap();
        let poses: Vec<pb::Pose> = r
            .predicted
            .unwrap()
            .poses
            .into_iter()
            .chain(r.continuation)
            .collect();
        // Each reply frame carries its rotations in the session's form only.
        for p in &poses {
            let (messages, packed) = (p.rotations.len(), p.rotation_xyzw.len());
            match encoding {
                PoseEncoding::Messages => assert_eq!((messages, packed), (walk.clip.joints(), 0)),
                PoseEncoding::Packed => assert_eq!((messages, packed), (0, 4 * walk.clip.joints())),
            }
        }
        replies.push(poses);
    }
    let (a, b) = (&replies[0], &replies[1]);
    assert!(a.len() > 40, "{} frames", a.len());
    assert_eq!(a.len(), b.len());
    for (p, q) in a.iter().zip(b) {
        assert_eq!((p.time, p.root), (q.time, q.root));
        assert_eq!(client::rotations(p), client::rotations(q));
    }
    // A clip streamed packed.
    let clip = |pose_encoding| {
        let mut c = c.clone();
        async move {
            let req = pb::StreamClipRequest {
                clip_id: walk.id,
                pacing: pb::Pacing::AsFastAsPossible as i32,
                pose_encoding,
                ..Default::default()
            };
            let mut stream = c.stream_clip(req).await.unwrap().into_inner();
            let mut poses = Vec::new();
            while let Some(m) = stream.message().await.unwrap() {
                poses.extend(m.poses);
            }
            poses
        }
    };
    let packed = clip(pb::PoseEncoding::Packed as i32).await;
    assert_eq!(packed.len(), walk.clip.frames());
    for (f, p) in packed.iter().enumerate() {
        assert!(p.rotations.is_empty());
        assert_eq!(client::rotations(p), walk.clip.frame_rotations(f));
    }
    let status = c
        .stream_clip(pb::StreamClipRequest {
            clip_id: walk.id,
            pose_encoding: 5,
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(status.code(), tonic::Code::InvalidArgument);
    assert!(status.message().contains("pose_encoding = 5"), "{status:?}");
}

/// Streams 2 s of the walk at 30 Hz, pushes, and checks the reply joins the motion.
#[tokio::test]
async fn full_session_joins_the_current_motion() {
    let s = server().await;
    let mut c = client::connect(&s.url()).await.unwrap();
    let index = s.index.load();
    let walk = &index.clips[0];
    let open = open(&walk.topology, 72.0, 1.8, pb::Pacing::AsFastAsPossible);
    let (mut session, opened) = SessionClient::open(&mut c, open).await.unwrap();
    assert_eq!(opened.joints as usize, walk.clip.joints());
    let step = (1.0 / 30.0 / walk.clip.frame_time).round() as usize;
    let mut last = None;
    let frames = (walk.clip.frames() / 4..walk.clip.frames()).step_by(step);
    for (i, f) in frames.take(60).enumerate() {
        let p = pose_of(&walk.clip, f, i as f64 / 30.0);
        last = Some(p.clone());
        assert!(session.send(In::Pose(p)).await);
    }
    let last = last.unwrap();
    let push = client::perturb(
        7,
        pb::Exertion::Back,
        [0.0, 0.0, -200.0],
        pb::ForceFrame::Heading,
        0.1,
    );
    session.send(push).await;
    let r = session.reaction(7).await.unwrap();
    let predicted = r.predicted.expect("predicted frames");
    assert!(!predicted.poses.is_empty());
    assert!(
        predicted
            .poses
            .iter()
            .all(|p| p.rotations.len() == walk.clip.joints())
    );
    let retrieval = r.retrieval.expect("retrieval");
    assert!(
        index.clips.iter().any(|c| c.id == retrieval.clip_id),
        "retrieved clip {} exists",
        retrieval.clip_id
    );
    let searched = if retrieval.fallback {
        retrieval.requested.unwrap()
    } else {
        retrieval.subset.unwrap()
    };
    assert_eq!(
        searched.exertion,
        pb::Exertion::Back as i32,
        "{retrieval:?}"
    );
    assert_eq!(
        searched.direction,
        pb::Direction::Front as i32,
        "{retrieval:?}"
    );
    assert!(!r.continuation.is_empty());
    // Joins without a jump: the first frame is near the last pose, and no step between frames
    // is larger than a fast body moves in one frame (5 m/s).
    let first = &r.continuation[0];
    assert!(
        dist(first, &last) < 0.1,
        "first continuation root {} m from the last pose",
        dist(first, &last)
    );
    let worst = first
        .rotations
        .iter()
        .zip(&last.rotations)
        .map(|(a, b)| angle(a, b))
        .fold(0.0, f32::max);
    assert!(
        worst < 20f32.to_radians(),
        "first continuation frame turns a joint by {}°",
        worst.to_degrees()
    );
    for w in r.continuation.windows(2) {
        let d = dist(&w[0], &w[1]);
        assert!(
            d < 5.0 * r.frame_time + 0.01,
            "root jumps {d} m in one frame"
        );
        assert!(w[1].time > w[0].time);
    }
}

#[tokio::test]
async fn playhead_session_with_real_time_pacing() {
    let s = server().await;
    let mut c = client::connect(&s.url()).await.unwrap();
    let index = s.index.load();
    let run = index.clips.iter().find(|c| c.name == "02_03").unwrap();
    let open = open(&run.topology, 0.0, 0.0, pb::Pacing::RealTime);
    let (mut session, _) = SessionClient::open(&mut c, open).await.unwrap();
    session
        .send(In::Playhead(pb::Playhead {
            clip_id: run.id,
            time: 0.5,
            frame_rate: 0.0,
        }))
        .await;
    let push = client::perturb(
        1,
        pb::Exertion::LeftShoulder,
        [100.0, 0.0, 0.0],
        pb::ForceFrame::World,
        0.2,
    );
    session.send(push).await;
    let (mut messages, mut frames, mut predicted) = (0, 0, false);
    loop {
        match session.next().await.unwrap().expect("stream open") {
            Out::Predicted(_) => predicted = true,
            Out::Continuation(c) => {
                assert!(predicted, "predicted frames come first");
                messages += 1;
                assert_eq!(c.offset as usize, frames);
                frames += c.poses.len();
                if c.last {
                    assert_eq!(frames, c.total as usize);
                    break;
                }
            }
            _ => {}
        }
    }
    assert!(frames > 1);
    assert_eq!(
        messages, frames,
        "real-time pacing sends one frame per message"
    );
}

#[tokio::test]
async fn a_playhead_gets_replies_at_the_rate_it_asks_for() {
    let s = server().await;
    let mut c = client::connect(&s.url()).await.unwrap();
    let index = s.index.load();
    let run = index.clips.iter().find(|c| c.name == "02_03").unwrap();
    let dt = run.clip.frame_time;
    assert!(dt < 1.0 / 100.0, "a 120 Hz capture");
    let open = open(&run.topology, 0.0, 0.0, pb::Pacing::AsFastAsPossible);
    let (mut session, _) = SessionClient::open(&mut c, open).await.unwrap();
    let (now, mut spans) = (0.5f64, Vec::new());
    for (id, rate) in [(1u64, 0.0f64), (2, 30.0), (3, 60.0)] {
        session
            .send(In::Playhead(pb::Playhead {
                clip_id: run.id,
                time: now,
                frame_rate: rate,
            }))
            .await;
        session
            .send(client::perturb(
                id,
                pb::Exertion::LeftShoulder,
                [120.0, 0.0, 0.0],
                pb::ForceFrame::World,
                0.1,
            ))
            .await;
        let r = session.reaction(id).await.unwrap();
        let want = if rate == 0.0 { dt } else { 1.0 / rate as f32 };
        assert!(
            (r.frame_time - want).abs() < 1e-6,
            "asked for {rate} Hz, got frames {} s apart",
            r.frame_time
        );
        // The predicted motion starts on the clip's pose at the playhead.
        let predicted = r.predicted.expect("predicted frames").poses;
        let at = index.clips.iter().position(|c| c.id == run.id).unwrap();
        let pose = pose_of(
            &index.clips[at].clip,
            (now / dt as f64).round() as usize,
            0.0,
        );
        let worst = predicted[0]
            .rotations
            .iter()
            .zip(&pose.rotations)
            .map(|(a, b)| angle(a, b))
            .fold(0.0f32, f32::max);
        assert!(
            worst < 1e-3,
            "{rate} Hz: first predicted pose {worst} rad off"
        );
        for w in predicted.windows(2).chain(r.continuation.windows(2)) {
            assert!(((w[1].time - w[0].time) as f32 - want).abs() < 1e-4);
        }
        spans.push((r.continuation.len() - 1) as f32 * r.frame_time);
    }
    // Whatever the rate, the continuation covers the same time.
    for span in &spans {
        assert!((span - spans[0]).abs() < 0.05, "{spans:?}");
    }
}

#[tokio::test]
async fn health_and_reflection_answer() {
    use tonic_reflection::pb::v1alpha::{
        ServerReflectionRequest, server_reflection_client::ServerReflectionClient,
        server_reflection_request::MessageRequest, server_reflection_response::MessageResponse,
    };
    let s = server().await;
    let ch = tonic::transport::Channel::from_shared(s.url())
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut health = tonic_health::pb::health_client::HealthClient::new(ch.clone());
    let r = health
        .check(tonic_health::pb::HealthCheckRequest {
            service: "recoil.v1.Recoil".into(),
        })
        .await
        .unwrap()
        .into_inner();
    let serving = tonic_health::pb::health_check_response::ServingStatus::Serving;
    assert_eq!(r.status, serving as i32);
    let mut refl = ServerReflectionClient::new(ch);
    let req = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut resp = refl
        .server_reflection_info(tokio_stream::iter(vec![req]))
        .await
        .unwrap()
        .into_inner();
    let m = resp.message().await.unwrap().unwrap();
    let Some(MessageResponse::ListServicesResponse(list)) = m.message_response else {
        panic!("{m:?}")
    };
    let names: Vec<String> = list.service.into_iter().map(|s| s.name).collect();
    assert!(names.contains(&"recoil.v1.Recoil".to_string()), "{names:?}");
    assert!(
        names.contains(&"grpc.health.v1.Health".to_string()),
        "{names:?}"
    );
}
