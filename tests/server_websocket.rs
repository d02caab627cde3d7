//! The browser transport: a real WebSocket client (tokio-tungstenite) against a real server on
//! 127.0.0.1:0. A full session over `/api/v1/session`; every bad input the gRPC session
//! refuses is refused here with the same code and the same reason; a vanished client frees
//! its session.

use std::time::Duration;

use futures::{SinkExt, StreamExt};
use prost::Message as _;
use recoil::server::client::{self, SessionClient, pose_of};
use recoil::server::config::Config;
use recoil::server::proto as pb;
use recoil::server::proto::client_message::Msg as In;
use recoil::server::proto::server_message::Msg as Out;
use recoil::server::testing::{TestServer, http_get, metric, small_index};
use tokio_tungstenite::tungstenite::Message;

type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// Frames a test reads before it gives up on seeing the end of a session.
const MAX_FRAMES: usize = 10_000;

fn config() -> Config {
    let mut c = Config::default();
    c.limits.max_message_bytes = 4096;
    c
}

async fn server() -> TestServer {
    TestServer::start(small_index().await.unwrap(), config())
        .await
        .unwrap()
}

async fn connect(s: &TestServer) -> Socket {
    let url = format!("ws://{}/api/v1/session", s.addr);
    tokio_tungstenite::connect_async(url).await.unwrap().0
}

async fn send(ws: &mut Socket, m: In) {
    let bytes = pb::ClientMessage { msg: Some(m) }.encode_to_vec();
    ws.send(Message::Binary(bytes.into())).await.unwrap();
}

/// The next server message, or `None` at the close.
async fn next(ws: &mut Socket) -> Option<Out> {
    for _ in 0..MAX_FRAMES {
        match ws.next().await? {
            Ok(Message::Binary(b)) => return pb::ServerMessage::decode(b).unwrap().msg,
            Ok(Message::Close(_)) | Err(_) => return None,
            Ok(_) => continue,
        }
    }
    panic!("no server message in {MAX_FRAMES} frames");
}

/// How a session ended on the socket: the error frame (if any) and the close code.
#[derive(Debug)]
struct End {
    error: Option<pb::SessionError>,
    close: Option<u16>,
}

async fn end_of(ws: &mut Socket) -> End {
    let mut error = None;
    for _ in 0..MAX_FRAMES {
        match ws.next().await {
            Some(Ok(Message::Binary(b))) => {
                if let Some(Out::Error(e)) = pb::ServerMessage::decode(b).unwrap().msg {
                    error = Some(e);
                }
            }
            Some(Ok(Message::Close(c))) => {
                let close = c.map(|c| u16::from(c.code));
                return End { error, close };
            }
            Some(Ok(_)) => continue,
            None | Some(Err(_)) => return End { error, close: None },
        }
    }
    panic!("the session did not end within {MAX_FRAMES} frames");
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

fn push(id: u64) -> In {
    client::perturb(
        id,
        pb::Exertion::LeftShoulder,
        [100.0, 0.0, 0.0],
        pb::ForceFrame::World,
        0.2,
    )
}

#[tokio::test]
async fn a_full_session_runs_over_the_websocket() {
    let s = server().await;
    let index = s.index.load();
    let rec = &index.clips[0];
    let mut ws = connect(&s).await;
    send(&mut ws, In::Open(open(&rec.topology))).await;
    let Some(Out::Opened(o)) = next(&mut ws).await else {
        panic!("opened comes first");
    };
    assert_eq!(o.joints as usize, rec.clip.skeleton.len());
    for f in 0..30 {
        send(
            &mut ws,
            In::Pose(pose_of(&rec.clip, f * 4, f as f64 / 30.0)),
        )
        .await;
    }
    send(&mut ws, push(7)).await;
    let (mut predicted, mut retrieval, mut frames) = (0, None, 0);
    for _ in 0..MAX_FRAMES {
        match next(&mut ws).await.expect("the session stays open") {
            Out::Predicted(p) => predicted = p.poses.len(),
            Out::Retrieval(r) => retrieval = Some(r),
            Out::Continuation(c) => {
                assert!(
                    predicted > 0,
                    "predicted frames come before the continuation"
                );
                frames += c.poses.len();
                if c.last {
                    assert_eq!(frames, c.total as usize);
                    break;
                }
            }
            other => panic!("unexpected {other:?}"),
        }
    }
    let r = retrieval.expect("a retrieval before the continuation");
    assert_eq!(r.event_id, 7);
    assert!(!r.clip_name.is_empty(), "{r:?}");
    assert!(frames > 0);
    // A clean close ends the session with OK: no error frame, close code 1000.
    ws.close(None).await.unwrap();
    let end = end_of(&mut ws).await;
    assert!(end.error.is_none(), "{end:?}");
}

/// The status a gRPC session ends with after `msgs`.
async fn grpc_status(c: &mut client::RecoilClient, msgs: &[In]) -> tonic::Status {
    let mut s = SessionClient::start(c).await.unwrap();
    for m in msgs {
        s.send(m.clone()).await;
    }
    loop {
        match s.next().await {
            Ok(Some(_)) => continue,
            Ok(None) => panic!("the gRPC session ended with OK after {msgs:?}"),
            Err(st) => return st,
        }
    }
}

/// The error frame and close code a WebSocket session ends with after `msgs`.
async fn ws_end(s: &TestServer, msgs: &[In]) -> End {
    let mut ws = connect(s).await;
    for m in msgs {
        send(&mut ws, m.clone()).await;
    }
    end_of(&mut ws).await
}

#[tokio::test]
async fn bad_input_gets_the_grpc_code_and_reason() {
    let s = server().await;
    let mut c = client::connect(&s.url()).await.unwrap();
    let index = s.index.load();
    let rec = &index.clips[0];
    let o = In::Open(open(&rec.topology));
    let good = pose_of(&rec.clip, 10, 1.0);
    let mut short = good.clone();
    short.rotations.pop();
    let mut nan = good.clone();
    nan.rotations[3].w = f32::NAN;
    let mut huge = good.clone();
    huge.rotations = vec![good.rotations[0]; 1000];
    let cases: Vec<(&str, Vec<In>)> = vec![
        ("pose before open", vec![In::Pose(good.clone())]),
        ("wrong joint count", vec![o.clone(), In::Pose(short)]),
        ("NaN rotation", vec![o.clone(), In::Pose(nan)]),
        ("push before pose", vec![o.clone(), push(1)]),
        ("open twice", vec![o.clone(), o.clone()]),
        ("unknown kind", vec![In::Open(open("no-such-kind"))]),
        ("oversized", vec![o.clone(), In::Pose(huge)]),
    ];
    for (what, msgs) in cases {
        let st = grpc_status(&mut c, &msgs).await;
        let end = ws_end(&s, &msgs).await;
        let e = end
            .error
            .as_ref()
            .unwrap_or_else(|| panic!("{what}: no error frame"));
        assert_eq!(e.code, st.code() as i32, "{what}: {e:?} vs {st:?}");
        assert_eq!(
            e.code_name,
            recoil::server::ws::code_name(st.code()),
            "{what}"
        );
        if what == "oversized" {
            // The two transports measure a message differently; both say why.
            assert!(e.message.contains("too large"), "{what}: {e:?}");
        } else {
            assert_eq!(e.message, st.message(), "{what}");
        }
        assert_eq!(end.close, Some(4000 + st.code() as u16), "{what}: {end:?}");
    }
    // Frames that are not protobuf ClientMessages.
    for (frame, reason) in [
        (Message::Text("{\"open\":{}}".into()), "binary frames"),
        (
            Message::Binary(vec![0xff; 9].into()),
            "not a recoil.v1.ClientMessage",
        ),
    ] {
        let mut ws = connect(&s).await;
        ws.send(frame).await.unwrap();
        let end = end_of(&mut ws).await;
        let e = end.error.expect("an error frame");
        assert_eq!(e.code_name, "INVALID_ARGUMENT");
        assert!(e.message.contains(reason), "{e:?}");
    }
    // The server is still fine.
    let (code, _) = http_get(s.addr, "/healthz").await.unwrap();
    assert_eq!(code, 200);
    assert_eq!(settle(&s, 0).await, 0);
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

async fn gauge(s: &TestServer) -> f64 {
    let (_, page) = http_get(s.addr, "/metrics").await.unwrap();
    metric(&page, "recoil_sessions_active")
}

#[tokio::test]
async fn a_vanished_client_frees_its_session() {
    let s = server().await;
    let index = s.index.load();
    let rec = &index.clips[0];
    let mut ws = connect(&s).await;
    send(&mut ws, In::Open(open(&rec.topology))).await;
    assert!(matches!(next(&mut ws).await, Some(Out::Opened(_))));
    send(&mut ws, In::Pose(pose_of(&rec.clip, 10, 0.0))).await;
    assert_eq!(s.handle.active_sessions(), 1);
    assert_eq!(gauge(&s).await, 1.0);
    // Gone without a close handshake: the TCP connection just drops.
    drop(ws);
    assert_eq!(settle(&s, 0).await, 0, "the session outlived its client");
    assert_eq!(gauge(&s).await, 0.0);
}
