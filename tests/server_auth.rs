//! Bearer tokens from a file of salted hashes: missing and wrong tokens are UNAUTHENTICATED on
//! gRPC and 401 on HTTP; the probes stay open; a good token works on both transports; a token's
//! session quota holds while another token's sessions go on.

use std::time::Duration;

use futures::SinkExt;
use prost::Message as _;
use recoil::server::auth::new_token;
use recoil::server::client::{self, pose_of};
use recoil::server::config::Config;
use recoil::server::proto as pb;
use recoil::server::proto::client_message::Msg as In;
use recoil::server::proto::server_message::Msg as Out;
use recoil::server::testing::{TestServer, http_get, http_get_bearer, small_index};
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::Code;
use tonic::metadata::MetadataValue;

/// A session stream opened with `token` (if any): the sender and the first server message.
async fn session(
    c: &mut client::RecoilClient,
    token: Option<&str>,
    open: &pb::Open,
) -> Result<
    (
        mpsc::Sender<pb::ClientMessage>,
        tonic::Streaming<pb::ServerMessage>,
    ),
    tonic::Status,
> {
    let (tx, rx) = mpsc::channel(8);
    tx.send(pb::ClientMessage {
        msg: Some(In::Open(open.clone())),
    })
    .await
    .unwrap();
    let mut req = tonic::Request::new(ReceiverStream::new(rx));
    if let Some(t) = token {
        let v: MetadataValue<_> = format!("Bearer {t}").parse().unwrap();
        req.metadata_mut().insert("authorization", v);
    }
    let mut stream = c.session(req).await?.into_inner();
    match stream.message().await? {
        Some(pb::ServerMessage {
            msg: Some(Out::Opened(_)),
        }) => Ok((tx, stream)),
        other => panic!("expected opened, got {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tokens_guard_grpc_and_http_and_quotas_hold() {
    let dir = tempfile::tempdir().unwrap();
    let (game, game_line) = new_token("game", 1);
    let (sim, sim_line) = new_token("sim", 0);
    let file = dir.path().join("tokens");
    std::fs::write(&file, format!("# test tokens\n{game_line}\n{sim_line}\n")).unwrap();
    let mut c = Config::default();
    c.auth.tokens_file = file;
    let s = TestServer::start(small_index().await.unwrap(), c)
        .await
        .unwrap();
    let index = s.index.load();
    let rec = &index.clips[0];
    let open = pb::Open {
        topology: rec.topology.clone(),
        mass: 70.0,
        height: 1.75,
        pacing: pb::Pacing::AsFastAsPossible as i32,
        skeleton: None,
        ..Default::default()
    };
    let mut grpc = client::connect(&s.url()).await.unwrap();

    // gRPC: missing and wrong tokens.
    let st = grpc
        .list_clips(pb::ListClipsRequest::default())
        .await
        .unwrap_err();
    assert_eq!(st.code(), Code::Unauthenticated, "{st:?}");
    assert_eq!(st.message(), "missing bearer token");
    let st = session(&mut grpc, Some("not-a-token"), &open)
        .await
        .unwrap_err();
    assert_eq!(st.code(), Code::Unauthenticated, "{st:?}");
    assert_eq!(st.message(), "invalid bearer token");
    assert!(!st.message().contains("not-a-token"));

    // HTTP: the probes stay open, the API wants the token.
    assert_eq!(http_get(s.addr, "/healthz").await.unwrap().0, 200);
    assert_eq!(http_get(s.addr, "/readyz").await.unwrap().0, 200);
    // So does the viewer's static page (it asks for a token before it reads any data).
    for path in ["/", "/viewer", "/web/js/app.js"] {
        assert_eq!(http_get(s.addr, path).await.unwrap().0, 200, "{path}");
    }
    let (code, body) = http_get(s.addr, "/api/v1/clips").await.unwrap();
    assert_eq!((code, body.as_str()), (401, "missing bearer token\n"));
    assert_eq!(
        http_get_bearer(s.addr, "/metrics", "wrong")
            .await
            .unwrap()
            .0,
        401
    );
    let (code, body) = http_get_bearer(s.addr, "/api/v1/clips", &sim)
        .await
        .unwrap();
    assert_eq!(code, 200, "{body}");

    // A good token runs a session; its quota of 1 refuses a second; another token is not held.
    let (tx, mut first) = session(&mut grpc, Some(&game), &open).await.unwrap();
    let st = match session(&mut grpc, Some(&game), &open).await {
        Ok(_) => panic!("the quota of 1 let a second session open"),
        Err(st) => st,
    };
    assert_eq!(st.code(), Code::ResourceExhausted, "{st:?}");
    assert!(
        st.message()
            .contains("token \"game\" holds its maximum of 1"),
        "{st:?}"
    );
    let (_sim_tx, _sim_stream) = session(&mut grpc, Some(&sim), &open).await.unwrap();
    tx.send(pb::ClientMessage {
        msg: Some(In::Pose(pose_of(&rec.clip, 5, 0.0))),
    })
    .await
    .unwrap();
    tx.send(pb::ClientMessage {
        msg: Some(client::perturb(
            1,
            pb::Exertion::Back,
            [0.0, 0.0, 150.0],
            pb::ForceFrame::World,
            0.1,
        )),
    })
    .await
    .unwrap();
    let mut got_continuation = false;
    while let Some(m) = first.message().await.unwrap() {
        if let Some(Out::Continuation(c)) = m.msg
            && c.last
        {
            got_continuation = true;
            break;
        }
    }
    assert!(got_continuation);
    // Ending the session frees the token's place.
    drop(tx);
    drop(first);
    let mut reopened = false;
    for _ in 0..500 {
        if session(&mut grpc, Some(&game), &open).await.is_ok() {
            reopened = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert!(reopened, "the token's place was not freed");

    // The WebSocket: refused without a token, served with one in the query.
    let url = format!("ws://{}/api/v1/session", s.addr);
    assert!(tokio_tungstenite::connect_async(&url).await.is_err());
    let (mut ws, _) = tokio_tungstenite::connect_async(format!("{url}?access_token={sim}"))
        .await
        .expect("a token in the query is accepted");
    let bytes = pb::ClientMessage {
        msg: Some(In::Open(open.clone())),
    }
    .encode_to_vec();
    ws.send(tokio_tungstenite::tungstenite::Message::Binary(
        bytes.into(),
    ))
    .await
    .unwrap();
}

/// The tokens file read again (as SIGHUP and `POST /admin/reload` do): a token added works, a
/// token removed is refused for new sessions while its open session goes on, and a broken file
/// is refused with its line while the tokens before it stay.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_tokens_file_reloads_without_dropping_sessions() {
    use recoil::server::client::SessionClient;
    use recoil::server::testing::http_post_bearer;
    let dir = tempfile::tempdir().unwrap();
    let (old, old_line) = new_token("old", 0);
    let (new, new_line) = new_token("new", 0);
    let file = dir.path().join("tokens");
    std::fs::write(&file, format!("{old_line}\n")).unwrap();
    let db = dir.path().join("small.db");
    recoil::server::testing::small_database(&db).await.unwrap();
    let mut c = Config::default();
    c.auth.tokens_file = file.clone();
    let s = TestServer::start_with_database(&db, c).await.unwrap();
    let index = s.index.load();
    let rec = &index.clips[0];
    let open = pb::Open {
        topology: rec.topology.clone(),
        mass: 70.0,
        height: 1.75,
        pacing: pb::Pacing::AsFastAsPossible as i32,
        skeleton: None,
        ..Default::default()
    };
    let mut grpc = client::connect(&s.url()).await.unwrap();
    let list = |token: &'static str| {
        client::authorized(pb::ListClipsRequest::default(), Some(token)).unwrap()
    };
    let (old, new): (&'static str, &'static str) = (old.leak(), new.leak());
    let (mut held, _) = SessionClient::open_with_token(&mut grpc, open.clone(), Some(old))
        .await
        .unwrap();
    assert_eq!(
        grpc.list_clips(list(new)).await.unwrap_err().code(),
        Code::Unauthenticated
    );

    // The new file: "old" removed, "new" added.
    std::fs::write(&file, format!("# rotated\n{new_line}\n")).unwrap();
    assert_eq!(s.handle.reload_tokens().unwrap(), Some(1));
    assert_eq!(
        grpc.list_clips(list(new))
            .await
            .unwrap()
            .into_inner()
            .clips
            .len(),
        3
    );
    let st = grpc.list_clips(list(old)).await.unwrap_err();
    assert_eq!(
        (st.code(), st.message()),
        (Code::Unauthenticated, "invalid bearer token")
    );
    let st = SessionClient::open_with_token(&mut grpc, open.clone(), Some(old))
        .await
        .err()
        .expect("a removed token opened a session");
    assert_eq!(st.code(), Code::Unauthenticated, "{st:?}");
    // The session opened with the removed token goes on.
    held.send(In::Pose(pose_of(&rec.clip, 5, 0.0))).await;
    held.send(client::perturb(
        1,
        pb::Exertion::Back,
        [0.0, 0.0, 150.0],
        pb::ForceFrame::World,
        0.1,
    ))
    .await;
    assert!(!held.reaction(1).await.unwrap().continuation.is_empty());
    let (_fresh, _) = SessionClient::open_with_token(&mut grpc, open.clone(), Some(new))
        .await
        .unwrap();

    // A broken file: refused with its line, and the tokens before it stay.
    std::fs::write(&file, format!("{new_line}\nbroken line\n")).unwrap();
    let e = format!("{:#}", s.handle.reload_tokens().unwrap_err());
    assert!(
        e.contains("tokens file refused; the tokens loaded before stay"),
        "{e}"
    );
    assert!(
        e.contains(":2: want NAME MAX_SESSIONS SALT_HEX SHA256_HEX"),
        "{e}"
    );
    assert!(grpc.list_clips(list(new)).await.is_ok());
    // POST /admin/reload says so too (422 naming the tokens), and reloads a good file.
    let (code, body) = http_post_bearer(s.addr, "/admin/reload", new)
        .await
        .unwrap();
    assert_eq!(code, 422, "{body}");
    assert!(body.starts_with("tokens: tokens file refused"), "{body}");
    std::fs::write(&file, format!("{new_line}\n{old_line}\n")).unwrap();
    let (code, body) = http_post_bearer(s.addr, "/admin/reload", new)
        .await
        .unwrap();
    assert_eq!(code, 200, "{body}");
    assert!(body.contains("\"tokens\":2"), "{body}");
    assert!(grpc.list_clips(list(old)).await.is_ok());
    held.send(client::perturb(
        2,
        pb::Exertion::Back,
        [0.0, 0.0, 150.0],
        pb::ForceFrame::World,
        0.1,
    ))
    .await;
    assert!(!held.reaction(2).await.unwrap().continuation.is_empty());
}
