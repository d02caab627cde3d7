//! Overload and slow clients, against a real server on 127.0.0.1:0 with real gRPC and WebSocket
//! clients: pushes past `limits.max_pushes_in_flight` are shed at once with a retry hint; a
//! client that stops reading is cut while 50 others carry on; `/readyz` reports draining
//! before streams close; connections past their age get GOAWAY while their streams go on; a
//! peer that does not answer keepalive pings is disconnected.

use std::time::{Duration, Instant};

use futures::{SinkExt, StreamExt};
use prost::Message as _;
use recoil::server::client::{self, SessionClient, pose_of};
use recoil::server::config::Config;
use recoil::server::proto as pb;
use recoil::server::proto::client_message::Msg as In;
use recoil::server::proto::server_message::Msg as Out;
use recoil::server::testing::{TestServer, http_get, metric, small_index};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio_tungstenite::tungstenite::Message;
use tonic::Code;

type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// Upper bound of every polling loop: 1,000 × 10 ms.
const POLLS: usize = 1000;

fn open(topology: &str, pacing: pb::Pacing) -> pb::Open {
    pb::Open {
        topology: topology.into(),
        mass: 70.0,
        height: 1.75,
        pacing: pacing as i32,
        skeleton: None,
        ..Default::default()
    }
}

fn push(id: u64) -> In {
    client::perturb(
        id,
        pb::Exertion::Back,
        [0.0, 0.0, 150.0],
        pb::ForceFrame::World,
        0.1,
    )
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

/// Polls `f` every 10 ms until it holds, at most [`POLLS`] times; whether it held.
async fn eventually(mut f: impl AsyncFnMut() -> bool) -> bool {
    for _ in 0..POLLS {
        if f().await {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    false
}

async fn counter(s: &TestServer, name: &str) -> f64 {
    metric(&http_get(s.addr, "/metrics").await.unwrap().1, name)
}

async fn ws_connect(s: &TestServer) -> Socket {
    let url = format!("ws://{}/api/v1/session", s.addr);
    tokio_tungstenite::connect_async(url).await.unwrap().0
}

async fn ws_send(ws: &mut Socket, m: In) {
    let bytes = pb::ClientMessage { msg: Some(m) }.encode_to_vec();
    ws.send(Message::Binary(bytes.into())).await.unwrap();
}

/// The error frame and close code that end a WebSocket session (bounded read).
async fn ws_end(ws: &mut Socket) -> (Option<pb::SessionError>, Option<u16>) {
    let mut error = None;
    for _ in 0..100_000 {
        match ws.next().await {
            Some(Ok(Message::Binary(b))) => {
                if let Some(Out::Error(e)) = pb::ServerMessage::decode(b).unwrap().msg {
                    error = Some(e);
                }
            }
            Some(Ok(Message::Close(c))) => return (error, c.map(|c| u16::from(c.code))),
            Some(Ok(_)) => continue,
            None | Some(Err(_)) => return (error, None),
        }
    }
    panic!("the WebSocket session did not end");
}

/// The bound is deterministic here: the engine has a single thread, and the test holds it, so
/// a push that got its place stays in flight (waiting for the engine) until the test lets go.
#[test]
fn pushes_past_the_bound_are_shed_at_once_with_a_retry_hint() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let mut c = Config::default();
        c.limits.max_pushes_in_flight = 1;
        c.limits.engine_threads = 1;
        c.limits.shed_retry_ms = 300;
        let s = TestServer::start(small_index().await.unwrap(), c)
            .await
            .unwrap();
        let index = s.index.load();
        let rec = &index.clips[0];
        let mut grpc = client::connect(&s.url()).await.unwrap();
        let fast = open(&rec.topology, pb::Pacing::AsFastAsPossible);
        let (mut a, _) = SessionClient::open(&mut grpc, fast.clone()).await.unwrap();
        let (mut b, _) = SessionClient::open(&mut grpc, fast.clone()).await.unwrap();
        let mut ws = ws_connect(&s).await;
        ws_send(&mut ws, In::Open(fast.clone())).await;
        for sess in [&a, &b] {
            sess.send(In::Pose(pose_of(&rec.clip, 5, 0.0))).await;
        }
        ws_send(&mut ws, In::Pose(pose_of(&rec.clip, 5, 0.0))).await;
        let shed_before = counter(&s, "recoil_pushes_shed_total").await;

        // Hold the engine's only thread.
        let (held_tx, held_rx) = tokio::sync::oneshot::channel();
        let (release_tx, release_rx) = std::sync::mpsc::channel::<()>();
        let blocker = s.handle.run_on_engine(move || {
            let _ = held_tx.send(());
            let _ = release_rx.recv();
        });
        held_rx.await.unwrap();

        a.send(push(1)).await;
        assert!(
            eventually(async || s.handle.pushes_in_flight() == 1).await,
            "a's push is in flight"
        );
        // b's push finds the bound reached: shed at once, with the hint.
        b.send(push(2)).await;
        let st = final_status(&mut b).await;
        assert_eq!(st.code(), Code::ResourceExhausted, "{st:?}");
        assert!(st.message().contains("pushes in flight"), "{st:?}");
        assert!(st.message().contains("retry in 300 ms"), "{st:?}");
        let hint = st.metadata().get("grpc-retry-pushback-ms");
        assert_eq!(hint.and_then(|v| v.to_str().ok()), Some("300"), "{st:?}");
        // The same on the WebSocket.
        ws_send(&mut ws, push(3)).await;
        let (error, close) = ws_end(&mut ws).await;
        let error = error.expect("an error frame");
        assert_eq!(error.code_name, "RESOURCE_EXHAUSTED");
        assert_eq!(error.retry_after_ms, 300);
        assert!(error.message.contains("pushes in flight"), "{error:?}");
        assert_eq!(close, Some(4008));
        assert_eq!(s.handle.pushes_in_flight(), 1, "shed pushes take no place");

        // Let go: a's push is answered in full, and its place is free again.
        release_tx.send(()).unwrap();
        blocker.await.unwrap().unwrap();
        let r = a.reaction(1).await.unwrap();
        assert!(r.retrieval.is_some() && !r.continuation.is_empty());
        assert!(eventually(async || s.handle.pushes_in_flight() == 0).await);
        a.send(push(4)).await;
        assert!(!a.reaction(4).await.unwrap().continuation.is_empty());
        let shed = counter(&s, "recoil_pushes_shed_total").await - shed_before;
        assert!(shed >= 2.0, "shed pushes are counted ({shed})");
    });
}

/// One session that never reads its replies, on a connection of its own, keeps pushing; 50
/// others on another connection push and read meanwhile. The silent one is cut with a clear
/// status once its queue is full; every other session gets every reaction.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_stops_reading_is_cut_and_50_others_carry_on() {
    let mut c = Config::default();
    c.limits.send_queue = 16;
    c.limits.max_events_per_second = 50.0;
    let s = TestServer::start(small_index().await.unwrap(), c)
        .await
        .unwrap();
    let index = s.index.load();
    let rec = index.clips[0].clone();
    let fast = open(&rec.topology, pb::Pacing::AsFastAsPossible);
    let cut_before = counter(&s, "recoil_clients_cut_total").await;

    let mut lone = client::connect(&s.url()).await.unwrap();
    let (mut silent, _) = SessionClient::open(&mut lone, fast.clone()).await.unwrap();
    silent.send(In::Pose(pose_of(&rec.clip, 5, 0.0))).await;

    let shared = client::connect(&s.url()).await.unwrap();
    let others: Vec<_> = (0..50)
        .map(|i| {
            let (mut grpc, open, clip) = (shared.clone(), fast.clone(), rec.clip.clone());
            tokio::spawn(async move {
                let (mut sess, _) = SessionClient::open(&mut grpc, open).await.unwrap();
                sess.send(In::Pose(pose_of(&clip, 5 + i % 20, 0.0))).await;
                let mut latencies = Vec::new();
                for k in 0..4 {
                    let t = Instant::now();
                    sess.send(push(k)).await;
                    let r = sess
                        .reaction(k)
                        .await
                        .expect("every reaction of the others");
                    assert!(r.retrieval.is_some() && !r.continuation.is_empty());
                    latencies.push(t.elapsed());
                }
                latencies
            })
        })
        .collect();

    // The silent client pushes (within its rate) until the server cuts it: bounded.
    let mut cut = false;
    for k in 0..400u64 {
        silent.send(push(k)).await;
        tokio::time::sleep(Duration::from_millis(25)).await;
        if counter(&s, "recoil_clients_cut_total").await > cut_before {
            cut = true;
            break;
        }
    }
    assert!(cut, "the silent client was never cut");

    let mut all: Vec<Duration> = Vec::new();
    for o in others {
        all.extend(o.await.expect("no other session failed"));
    }
    all.sort();
    assert_eq!(all.len(), 200);
    eprintln!(
        "others while the silent client was cut: push -> full reaction p50 {:?}, p99 {:?} \
         (debug build, 200 pushes)",
        all[all.len() / 2],
        all[all.len() * 99 / 100]
    );
    // The silent client, reading at last, finds what was buffered, then the reason.
    let st = final_status(&mut silent).await;
    assert_eq!(st.code(), Code::ResourceExhausted, "{st:?}");
    assert!(st.message().contains("not reading"), "{st:?}");
    assert!(eventually(async || s.handle.active_sessions() == 0).await);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_websocket_client_that_stops_reading_is_cut() {
    let mut c = Config::default();
    c.limits.send_queue = 16;
    c.limits.max_events_per_second = 50.0;
    let s = TestServer::start(small_index().await.unwrap(), c)
        .await
        .unwrap();
    let index = s.index.load();
    let rec = &index.clips[0];
    let cut_before = counter(&s, "recoil_clients_cut_total").await;
    let mut ws = ws_connect(&s).await;
    ws_send(
        &mut ws,
        In::Open(open(&rec.topology, pb::Pacing::AsFastAsPossible)),
    )
    .await;
    ws_send(&mut ws, In::Pose(pose_of(&rec.clip, 5, 0.0))).await;
    let mut cut = false;
    for k in 0..1000u64 {
        if ws
            .send(Message::Binary(
                pb::ClientMessage { msg: Some(push(k)) }
                    .encode_to_vec()
                    .into(),
            ))
            .await
            .is_err()
        {
            break;
        }
        tokio::time::sleep(Duration::from_millis(25)).await;
        if counter(&s, "recoil_clients_cut_total").await > cut_before {
            cut = true;
            break;
        }
    }
    assert!(cut, "the silent WebSocket client was never cut");
    // Its slot is freed without the client doing anything.
    assert!(eventually(async || s.handle.active_sessions() == 0).await);
    // Reading now, it finds the end of the stream (and the reason, if the last frames fit).
    let (error, _) = ws_end(&mut ws).await;
    if let Some(e) = error {
        assert_eq!(e.code_name, "RESOURCE_EXHAUSTED");
        assert!(e.message.contains("not reading"), "{e:?}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn readyz_reports_draining_while_sessions_go_on_then_they_close() {
    let mut c = Config::default();
    c.server.drain_seconds = 5.0;
    c.server.shutdown_grace = 5.0;
    let mut s = TestServer::start(small_index().await.unwrap(), c)
        .await
        .unwrap();
    let index = s.index.load();
    let rec = &index.clips[0];
    let mut grpc = client::connect(&s.url()).await.unwrap();
    let fast = open(&rec.topology, pb::Pacing::AsFastAsPossible);
    let (mut sess, _) = SessionClient::open(&mut grpc, fast.clone()).await.unwrap();
    sess.send(In::Pose(pose_of(&rec.clip, 5, 0.0))).await;
    assert_eq!(http_get(s.addr, "/readyz").await.unwrap().0, 200);
    s.signal_shutdown();
    let addr = s.addr;
    assert!(
        eventually(async || http_get(addr, "/readyz").await.unwrap().0 == 503).await,
        "readyz never reported draining"
    );
    let (_, body) = http_get(addr, "/readyz").await.unwrap();
    assert!(body.starts_with("draining\n"), "{body:?}");
    // Draining: the open session is still served.
    sess.send(push(1)).await;
    let r = sess.reaction(1).await.expect("served while draining");
    assert!(!r.continuation.is_empty());
    // Then streams close with UNAVAILABLE.
    let st = final_status(&mut sess).await;
    assert_eq!(st.code(), Code::Unavailable, "{st:?}");
    s.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_connection_past_its_age_gets_goaway_and_its_streams_go_on() {
    let mut c = Config::default();
    c.server.max_connection_age = 0.3;
    c.server.max_connection_age_grace = 30.0;
    let s = TestServer::start(small_index().await.unwrap(), c)
        .await
        .unwrap();
    let index = s.index.load();
    let rec = &index.clips[0];
    let before = counter(&s, "recoil_connections_aged_total").await;
    let mut grpc = client::connect(&s.url()).await.unwrap();
    let fast = open(&rec.topology, pb::Pacing::AsFastAsPossible);
    let (mut sess, _) = SessionClient::open(&mut grpc, fast.clone()).await.unwrap();
    sess.send(In::Pose(pose_of(&rec.clip, 5, 0.0))).await;
    let aged = eventually(async || counter(&s, "recoil_connections_aged_total").await > before);
    assert!(aged.await, "no connection reached its age");
    // The stream opened before GOAWAY goes on over the old connection...
    sess.send(push(1)).await;
    assert!(!sess.reaction(1).await.unwrap().continuation.is_empty());
    // ...and the channel opens new sessions over a new one. A call that races the GOAWAY can
    // be cancelled before it was sent (tonic reports CANCELLED); a client retries it.
    let mut again = None;
    for _ in 0..3 {
        match SessionClient::open(&mut grpc, fast.clone()).await {
            Ok((s, _)) => {
                again = Some(s);
                break;
            }
            Err(st) if matches!(st.code(), Code::Cancelled | Code::Unavailable) => continue,
            Err(st) => panic!("{st:?}"),
        }
    }
    let mut again = again.expect("a new session after GOAWAY");
    again.send(In::Pose(pose_of(&rec.clip, 5, 0.0))).await;
    again.send(push(2)).await;
    assert!(!again.reaction(2).await.unwrap().continuation.is_empty());
}

/// A raw HTTP/2 peer that sends the preface and its settings, then never answers: the server's
/// keepalive ping goes unanswered and the server closes the connection.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_peer_that_ignores_keepalive_pings_is_disconnected() {
    let mut c = Config::default();
    c.server.http2_keepalive_interval = 0.2;
    c.server.http2_keepalive_timeout = 0.2;
    let s = TestServer::start(small_index().await.unwrap(), c)
        .await
        .unwrap();
    let mut tcp = tokio::net::TcpStream::connect(s.addr).await.unwrap();
    tcp.write_all(b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n")
        .await
        .unwrap();
    // An empty SETTINGS frame: length 0, type 4, no flags, stream 0.
    tcp.write_all(&[0, 0, 0, 4, 0, 0, 0, 0, 0]).await.unwrap();
    let mut seen = Vec::new();
    let mut buf = [0u8; 4096];
    let closed = tokio::time::timeout(Duration::from_secs(10), async {
        loop {
            match tcp.read(&mut buf).await {
                Ok(0) | Err(_) => return,
                Ok(n) => seen.extend_from_slice(&buf[..n]),
            }
        }
    })
    .await;
    assert!(closed.is_ok(), "the silent peer was never disconnected");
    // Walk the frames the server sent: a PING (type 6) came before the close.
    let (mut at, mut ping) = (0, false);
    while at + 9 <= seen.len() {
        let len = u32::from_be_bytes([0, seen[at], seen[at + 1], seen[at + 2]]) as usize;
        ping |= seen[at + 3] == 6 && seen[at + 4] & 1 == 0;
        at += 9 + len;
    }
    assert!(ping, "no keepalive ping before the close");
}
