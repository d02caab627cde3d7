//! Limits: sessions, message size, pose and event rates, idle timeout; and a client that
//! vanishes frees its session at once.

use std::time::Duration;

use recoil::server::client::{self, SessionClient, pose_of};
use recoil::server::config::Config;
use recoil::server::proto as pb;
use recoil::server::proto::client_message::Msg as In;
use recoil::server::testing::{TestServer, small_index};
use tonic::Code;

fn config() -> Config {
    let mut c = Config::default();
    c.limits.max_sessions = 2;
    c.limits.max_poses_per_second = 20.0;
    c.limits.max_events_per_second = 2.0;
    c.limits.idle_timeout = 0.5;
    c.limits.max_message_bytes = 4096;
    c
}

struct Fixture {
    server: TestServer,
    client: client::RecoilClient,
    open: pb::Open,
    clip: std::sync::Arc<recoil::mocap::Clip>,
}

async fn fixture() -> Fixture {
    let server = TestServer::start(small_index().await.unwrap(), config())
        .await
        .unwrap();
    let client = client::connect(&server.url()).await.unwrap();
    let index = server.index.load();
    let open = pb::Open {
        topology: index.clips[0].topology.clone(),
        mass: 70.0,
        height: 1.7,
        pacing: pb::Pacing::RealTime as i32,
        skeleton: None,
        ..Default::default()
    };
    let clip = index.clips[0].clip.clone();
    Fixture {
        server,
        client,
        open,
        clip,
    }
}

async fn final_status(s: &mut SessionClient) -> tonic::Status {
    loop {
        match s.next().await {
            Ok(Some(_)) => continue,
            Ok(None) => panic!("ended with OK"),
            Err(st) => return st,
        }
    }
}

/// Waits (bounded, 5 s) until the server holds `n` sessions; returns the count it saw last.
async fn settle(server: &TestServer, n: usize) -> usize {
    for _ in 0..500 {
        if server.handle.active_sessions() == n {
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    server.handle.active_sessions()
}

fn push(id: u64) -> In {
    client::perturb(
        id,
        pb::Exertion::Waist,
        [0.0, 0.0, 150.0],
        pb::ForceFrame::World,
        0.1,
    )
}

#[tokio::test]
async fn session_count_is_capped_and_a_vanished_client_frees_its_slot() {
    let mut f = fixture().await;
    let (a, _) = SessionClient::open(&mut f.client, f.open.clone())
        .await
        .unwrap();
    let (mut b, _) = SessionClient::open(&mut f.client, f.open.clone())
        .await
        .unwrap();
    assert_eq!(f.server.handle.active_sessions(), 2);
    let mut c = SessionClient::start(&mut f.client).await.unwrap();
    c.send(In::Open(f.open.clone())).await;
    let st = final_status(&mut c).await;
    assert_eq!(st.code(), Code::ResourceExhausted);
    assert!(st.message().contains("maximum of 2 sessions"), "{st:?}");
    // `b` vanishes mid-stream, while its real-time continuation is being sent.
    b.send(In::Pose(pose_of(&f.clip, 5, 0.0))).await;
    b.send(push(1)).await;
    loop {
        if let Some(pb::server_message::Msg::Continuation(_)) = b.next().await.unwrap() {
            break;
        }
    }
    drop(b);
    assert_eq!(
        settle(&f.server, 1).await,
        1,
        "dropping the stream frees its session"
    );
    // A client whose whole connection goes away frees its session too.
    let mut other = client::connect(&f.server.url()).await.unwrap();
    let (d, _) = SessionClient::open(&mut other, f.open.clone())
        .await
        .unwrap();
    assert_eq!(f.server.handle.active_sessions(), 2);
    drop(d);
    drop(other);
    assert_eq!(settle(&f.server, 1).await, 1);
    drop(a);
    assert_eq!(settle(&f.server, 0).await, 0);
}

#[tokio::test]
async fn pose_and_event_rates_are_limited() {
    let mut f = fixture().await;
    let (mut s, opened) = SessionClient::open(&mut f.client, f.open.clone())
        .await
        .unwrap();
    assert_eq!(opened.max_poses_per_second, 20.0);
    for i in 0..60 {
        s.send(In::Pose(pose_of(&f.clip, i, i as f64 * 0.001)))
            .await;
    }
    let st = final_status(&mut s).await;
    assert_eq!(st.code(), Code::ResourceExhausted);
    assert!(st.message().contains("20 poses per second"), "{st:?}");
    let (mut s, _) = SessionClient::open(&mut f.client, f.open.clone())
        .await
        .unwrap();
    s.send(In::Pose(pose_of(&f.clip, 5, 0.0))).await;
    for i in 0..6 {
        s.send(push(i)).await;
    }
    let st = final_status(&mut s).await;
    assert_eq!(st.code(), Code::ResourceExhausted);
    assert!(
        st.message().contains("2 perturbations per second"),
        "{st:?}"
    );
}

#[tokio::test]
async fn idle_sessions_time_out() {
    let mut f = fixture().await;
    let (mut s, _) = SessionClient::open(&mut f.client, f.open.clone())
        .await
        .unwrap();
    let st = final_status(&mut s).await;
    assert_eq!(st.code(), Code::DeadlineExceeded);
    assert!(st.message().contains("idle timeout"), "{st:?}");
    assert_eq!(settle(&f.server, 0).await, 0);
}

/// The idle timer is moved on, not re-made, while messages come: a session streaming for three
/// timeouts' worth stays open, then times out once it goes quiet.
#[tokio::test]
async fn a_streaming_session_outlives_the_idle_timeout_and_times_out_once_quiet() {
    let mut f = fixture().await;
    let (mut s, _) = SessionClient::open(&mut f.client, f.open.clone())
        .await
        .unwrap();
    for k in 0..8 {
        s.send(In::Pose(pose_of(&f.clip, k, k as f64 * 0.2))).await;
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    s.send(push(1)).await;
    assert!(!s.reaction(1).await.unwrap().continuation.is_empty());
    let st = tokio::time::timeout(Duration::from_secs(10), final_status(&mut s))
        .await
        .expect("the session timed out within 10 s of going quiet");
    assert_eq!(st.code(), Code::DeadlineExceeded, "{st:?}");
    assert!(st.message().contains("idle timeout"), "{st:?}");
    assert_eq!(settle(&f.server, 0).await, 0);
}

#[tokio::test]
async fn oversized_messages_are_refused() {
    let mut f = fixture().await;
    let (mut s, _) = SessionClient::open(&mut f.client, f.open.clone())
        .await
        .unwrap();
    let mut pose = pose_of(&f.clip, 5, 0.0);
    let q = pose.rotations[0];
    pose.rotations = vec![q; 1000];
    s.send(In::Pose(pose)).await;
    let st = final_status(&mut s).await;
    assert_eq!(st.code(), Code::ResourceExhausted, "{st:?}");
    assert!(st.message().contains("too large"), "{st:?}");
    // The server is still fine.
    let (mut s, _) = SessionClient::open(&mut f.client, f.open.clone())
        .await
        .unwrap();
    s.send(In::Pose(pose_of(&f.clip, 5, 0.0))).await;
    s.send(push(3)).await;
    assert!(!s.reaction(3).await.unwrap().continuation.is_empty());
}
