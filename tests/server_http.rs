//! The HTTP side on the gRPC port (health, readiness, metrics, JSON listings) and graceful
//! shutdown with streams open.

use recoil::server::client::{self, SessionClient, pose_of};
use recoil::server::config::Config;
use recoil::server::proto as pb;
use recoil::server::proto::client_message::Msg as In;
use recoil::server::testing::{TestServer, http_get, small_index};
use tonic::Code;

async fn server(grace: f64) -> TestServer {
    let mut c = Config::default();
    c.server.shutdown_grace = grace;
    TestServer::start(small_index().await.unwrap(), c)
        .await
        .unwrap()
}

#[tokio::test]
async fn health_readiness_and_json_listings() {
    let s = server(5.0).await;
    assert_eq!(http_get(s.addr, "/healthz").await.unwrap().0, 200);
    let (code, body) = http_get(s.addr, "/readyz").await.unwrap();
    assert_eq!(code, 200);
    assert!(body.starts_with("ready\nsnapshot sha256:"), "{body:?}");
    let (code, body) = http_get(s.addr, "/api/v1/skeletons").await.unwrap();
    assert_eq!(code, 200);
    let kinds: serde_json::Value = serde_json::from_str(&body).unwrap();
    let topology = kinds[0]["topology"].as_str().unwrap().to_string();
    assert_eq!(kinds[0]["clips"], 3);
    let (code, body) = http_get(s.addr, &format!("/api/v1/skeletons/{topology}"))
        .await
        .unwrap();
    assert_eq!(code, 200);
    let skel: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert_eq!(skel["joints"][0]["parent"], -1);
    let (_, body) = http_get(s.addr, "/api/v1/clips?motion=jump").await.unwrap();
    let clips: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert_eq!(clips.as_array().unwrap().len(), 1);
    assert_eq!(clips[0]["name"], "02_04");
    assert_eq!(
        http_get(s.addr, "/api/v1/clips?motion=fly")
            .await
            .unwrap()
            .0,
        400
    );
    assert_eq!(
        http_get(s.addr, "/api/v1/skeletons/none").await.unwrap().0,
        404
    );
}

#[tokio::test]
async fn graceful_shutdown_closes_open_streams_with_a_clear_status() {
    let mut s = server(2.0).await;
    let mut c = client::connect(&s.url()).await.unwrap();
    let index = s.index.load();
    let rec = &index.clips[0];
    let open = pb::Open {
        topology: rec.topology.clone(),
        pacing: pb::Pacing::RealTime as i32,
        skeleton: None,
        ..Default::default()
    };
    let (mut idle, _) = SessionClient::open(&mut c, open.clone()).await.unwrap();
    let (mut busy, _) = SessionClient::open(&mut c, open).await.unwrap();
    busy.send(In::Pose(pose_of(&rec.clip, 3, 0.0))).await;
    busy.send(client::perturb(
        1,
        pb::Exertion::Back,
        [0.0, 0.0, 90.0],
        pb::ForceFrame::World,
        0.1,
    ))
    .await;
    while !matches!(
        busy.next().await.unwrap(),
        Some(pb::server_message::Msg::Continuation(_))
    ) {}
    let req = pb::StreamClipRequest {
        clip_id: rec.id,
        pacing: pb::Pacing::RealTime as i32,
        ..Default::default()
    };
    let mut clip_stream = c.stream_clip(req).await.unwrap().into_inner();
    clip_stream.message().await.unwrap().unwrap();
    assert_eq!(s.handle.active_sessions(), 2);
    s.signal_shutdown();
    for st in [
        idle.finish().await.unwrap_err(),
        busy.finish().await.unwrap_err(),
    ] {
        assert_eq!(st.code(), Code::Unavailable, "{st:?}");
        assert_eq!(st.message(), "server shutting down");
    }
    let st = loop {
        match clip_stream.message().await {
            Ok(Some(_)) => continue,
            Ok(None) => panic!("clip stream ended with OK"),
            Err(st) => break st,
        }
    };
    assert_eq!(st.code(), Code::Unavailable);
    let handle = s.handle.clone();
    let addr = s.addr;
    drop(c);
    s.shutdown().await.unwrap();
    assert_eq!(handle.active_sessions(), 0);
    assert!(
        tokio::net::TcpStream::connect(addr).await.is_err(),
        "no longer accepting"
    );
}
