//! /metrics changes as sessions run (its own test binary: the recorder is process-wide).

use std::time::Duration;

use recoil::server::client::{self, SessionClient, pose_of};
use recoil::server::config::Config;
use recoil::server::proto as pb;
use recoil::server::proto::client_message::Msg as In;
use recoil::server::testing::{TestServer, http_get, metric, small_index};
use tonic::Code;

async fn server(grace: f64) -> TestServer {
    let mut c = Config::default();
    c.server.shutdown_grace = grace;
    TestServer::start(small_index().await.unwrap(), c)
        .await
        .unwrap()
}

#[tokio::test]
async fn metrics_change_as_sessions_run() {
    let s = server(5.0).await;
    let page = || async { http_get(s.addr, "/metrics").await.unwrap().1 };
    let before = page().await;
    let mut c = client::connect(&s.url()).await.unwrap();
    let index = s.index.load();
    let open = pb::Open {
        topology: index.clips[0].topology.clone(),
        pacing: pb::Pacing::AsFastAsPossible as i32,
        skeleton: None,
        ..Default::default()
    };
    let (mut session, _) = SessionClient::open(&mut c, open).await.unwrap();
    session
        .send(In::Pose(pose_of(&index.clips[0].clip, 3, 0.0)))
        .await;
    session
        .send(client::perturb(
            1,
            pb::Exertion::Back,
            [0.0, 0.0, 90.0],
            pb::ForceFrame::World,
            0.1,
        ))
        .await;
    session.reaction(1).await.unwrap();
    let during = page().await;
    assert_eq!(metric(&during, "recoil_sessions_active"), 1.0, "{during}");
    assert!(metric(&during, "recoil_events_total") >= metric(&before, "recoil_events_total") + 1.0);
    assert!(metric(&during, "recoil_poses_total") >= metric(&before, "recoil_poses_total") + 1.0);
    // Every stage of the push is timed, the character's motion around it too.
    for stage in [
        "motion", "classify", "predict", "locate", "retrieve", "blend", "engine",
    ] {
        let key = format!("recoil_stage_seconds_count{{stage=\"{stage}\"}}");
        let count = |p: &str| metric(p, &key);
        assert!(count(&during) >= count(&before) + 1.0, "{stage}: {during}");
    }
    assert!(metric(&during, "recoil_reaction_seconds_count") >= 1.0);
    // A bad message counts as an error by code.
    session.send(In::Pose(pb::Pose::default())).await;
    assert_eq!(
        session.finish().await.unwrap_err().code(),
        Code::InvalidArgument
    );
    for _ in 0..100 {
        if metric(&page().await, "recoil_sessions_active") == 0.0 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let after = page().await;
    assert_eq!(metric(&after, "recoil_sessions_active"), 0.0);
    assert!(
        metric(&after, "recoil_errors_total{code=\"InvalidArgument\"}") >= 1.0,
        "{after}"
    );
}
