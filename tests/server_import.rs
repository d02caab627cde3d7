//! `POST /api/v1/bvh` against a real server: a capture of another skeleton family (Z-up, in
//! inches) comes back in metres and Y-up, on its own joints, mapped onto the database, thinned
//! to 60 poses per second; its skeleton then works in `/api/v1/trace` and opens a session. Bad
//! files are answered 422 with the reader's line, and the server goes on.

use prost::Message as _;
use recoil::server::client::{self, SessionClient};
use recoil::server::config::Config;
use recoil::server::proto as pb;
use recoil::server::proto::client_message::Msg as In;
use recoil::server::testing::{TestServer, http_get, http_post_body, small_index};

fn f(v: &serde_json::Value) -> f32 {
    v.as_f64().unwrap() as f32
}

fn pose(p: &serde_json::Value) -> pb::Pose {
    let r = &p["root"];
    pb::Pose {
        time: p["time"].as_f64().unwrap(),
        root: Some(pb::Vec3 {
            x: f(&r["x"]),
            y: f(&r["y"]),
            z: f(&r["z"]),
        }),
        rotations: p["rotations"]
            .as_array()
            .unwrap()
            .iter()
            .map(|q| pb::Quat {
                x: f(&q["x"]),
                y: f(&q["y"]),
                z: f(&q["z"]),
                w: f(&q["w"]),
            })
            .collect(),
        ..Default::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_posted_capture_of_another_skeleton_plays_traces_and_opens_a_session() {
    let s = TestServer::start(small_index().await.unwrap(), Config::default())
        .await
        .unwrap();
    let path = recoil::mocap::data_dir()
        .expect("shared mocap (set RECOIL_MOCAP_DIR)")
        .join("animdrawings/walk/walk.bvh");
    let bytes = std::fs::read(&path).unwrap();
    let file = recoil::mocap::bvh::parse(&bytes).unwrap();
    let (code, body) = http_post_body(s.addr, "/api/v1/bvh?name=walk.bvh", &bytes)
        .await
        .unwrap();
    assert_eq!(code, 200, "{body}");
    let imp: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert_eq!(imp["name"], "walk.bvh");
    let skel = &imp["skeleton"];
    let hash = imp["skeleton"]["topology"]
        .as_str()
        .unwrap()
        .strip_prefix("client:")
        .expect("a client topology")
        .to_string();
    let joints = skel["joints"].as_array().unwrap();
    assert_eq!(joints.len(), file.skeleton.len(), "the file's own joints");
    assert_eq!(joints[0]["parent"], -1);
    // Inches to metres.
    let scale = f(&imp["scale"]);
    assert!((scale - 0.0254).abs() < 0.0254 * 0.05, "scale {scale}");
    // 120 Hz thinned to 60.
    let ft = imp["frame_time"].as_f64().unwrap();
    assert!((ft - 2.0 * file.frame_time as f64).abs() < 1e-6, "{ft}");
    let poses = imp["poses"].as_array().unwrap();
    assert_eq!(poses.len(), file.frames().div_ceil(2));
    assert_eq!(
        imp["frames_in_file"].as_u64().unwrap() as usize,
        file.frames()
    );
    // Y up, in metres: the hips stand at a person's hip height above the floor.
    let hip = f(&poses[0]["root"]["y"]);
    assert!((0.4..1.4).contains(&hip), "hips at {hip} m");
    let names: Vec<&str> = joints.iter().map(|j| j["name"].as_str().unwrap()).collect();
    let exertions = skel["exertion_joints"].as_array().unwrap();
    assert_eq!(exertions.len(), 4, "{exertions:?}");
    for e in exertions {
        assert!(names.contains(&e[1].as_str().unwrap()), "{e}");
    }
    let m = &imp["mapping"];
    assert!(f(&m["coverage"]) > 0.5, "{m}");

    // Its skeleton traces (by hash) as a database kind does.
    let frames = pb::ClipFrames {
        clip_id: 0,
        frame_time: ft as f32,
        poses: poses.iter().take(120).map(pose).collect(),
    };
    let (code, body) = http_post_body(
        s.addr,
        &format!("/api/v1/trace?topology=client:{hash}"),
        &frames.encode_to_vec(),
    )
    .await
    .unwrap();
    assert_eq!(code, 200, "{body}");
    let tr: serde_json::Value = serde_json::from_str(&body).unwrap();
    // The joints with a segment mass, named as in the file.
    let plotted = tr["joints"].as_array().unwrap();
    assert!(plotted.len() >= 10, "{plotted:?}");
    assert!(
        plotted.iter().all(|j| names.contains(&j.as_str().unwrap())),
        "{plotted:?}"
    );
    assert!(!tr["momentum"].as_array().unwrap().is_empty());
    let (code, body) = http_post_body(
        s.addr,
        "/api/v1/trace?topology=client:0000",
        &frames.encode_to_vec(),
    )
    .await
    .unwrap();
    assert_eq!(code, 404, "{body}");

    // And it opens a session that streams its poses and is pushed.
    let mut c = client::connect(&s.url()).await.unwrap();
    let open = pb::Open {
        skeleton: Some(pb::ClientSkeleton {
            joints: joints
                .iter()
                .map(|j| pb::Joint {
                    name: j["name"].as_str().unwrap().into(),
                    parent: j["parent"].as_i64().unwrap() as i32,
                    offset: Some(pb::Vec3 {
                        x: f(&j["offset"][0]),
                        y: f(&j["offset"][1]),
                        z: f(&j["offset"][2]),
                    }),
                })
                .collect(),
            reference: skel["reference"]
                .as_array()
                .unwrap()
                .iter()
                .map(|q| pb::Quat {
                    x: f(&q[0]),
                    y: f(&q[1]),
                    z: f(&q[2]),
                    w: f(&q[3]),
                })
                .collect(),
        }),
        mass: 70.0,
        pacing: pb::Pacing::AsFastAsPossible as i32,
        ..Default::default()
    };
    let (mut session, opened) = SessionClient::open(&mut c, open).await.unwrap();
    assert_eq!(opened.joints as usize, joints.len());
    for p in poses.iter().take(90) {
        session.send(In::Pose(pose(p))).await;
    }
    session
        .send(client::perturb(
            1,
            pb::Exertion::Back,
            [0.0, 0.0, 250.0],
            pb::ForceFrame::Heading,
            0.1,
        ))
        .await;
    let r = session.reaction(1).await.unwrap();
    assert!(!r.continuation.is_empty());
    assert!(
        r.continuation
            .iter()
            .all(|p| p.rotations.len() == joints.len())
    );
}

#[tokio::test]
async fn bad_files_are_refused_with_the_line_and_the_server_goes_on() {
    let s = TestServer::start(small_index().await.unwrap(), Config::default())
        .await
        .unwrap();
    let (code, body) = http_post_body(s.addr, "/api/v1/bvh", b"").await.unwrap();
    assert_eq!(code, 422);
    assert!(body.contains("empty"), "{body}");
    let broken = "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 oops\n";
    let (code, body) = http_post_body(s.addr, "/api/v1/bvh?name=broken.bvh", broken.as_bytes())
        .await
        .unwrap();
    assert_eq!(code, 422);
    assert!(body.starts_with("broken.bvh:4"), "{body}");
    let (code, body) = http_post_body(s.addr, "/api/v1/bvh", &[0xff, 0xfe, 0x00, 0x41])
        .await
        .unwrap();
    assert_eq!(code, 422, "{body}");
    assert_eq!(http_get(s.addr, "/healthz").await.unwrap().0, 200);
}
