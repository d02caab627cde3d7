//! `server.admin_listen`: `/metrics` and `/admin/*` on an address of their own and nowhere else,
//! while `/healthz`, `/readyz`, the API and gRPC stay on the serving port — on a server in the
//! test process and on `recoil serve` (both ports 0, the addresses as the server reports them).

use std::io::BufRead as _;
use std::process::{Command, Stdio};

use recoil::server::client;
use recoil::server::config::Config;
use recoil::server::proto as pb;
use recoil::server::testing::{TestServer, http_get, http_post, small_database};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_and_admin_move_to_their_own_address() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("small.db");
    small_database(&db).await.unwrap();
    let mut c = Config::default();
    c.server.admin_listen = "127.0.0.1:0".into();
    let s = TestServer::start_with_database(&db, c).await.unwrap();
    let admin = s.admin_addr.expect("the admin address is bound");
    assert_ne!(admin.port(), 0);
    assert_ne!(admin, s.addr);

    // The serving port: probes, API and gRPC as before; metrics and admin are gone.
    assert_eq!(http_get(s.addr, "/healthz").await.unwrap().0, 200);
    let (code, body) = http_get(s.addr, "/readyz").await.unwrap();
    assert_eq!(code, 200, "{body}");
    assert_eq!(http_get(s.addr, "/api/v1/clips").await.unwrap().0, 200);
    assert_eq!(http_get(s.addr, "/metrics").await.unwrap().0, 404);
    assert_eq!(http_post(s.addr, "/admin/reload").await.unwrap().0, 404);
    let mut grpc = client::connect(&s.url()).await.unwrap();
    let clips = grpc
        .list_clips(pb::ListClipsRequest::default())
        .await
        .unwrap()
        .into_inner()
        .clips;
    assert_eq!(clips.len(), 3);

    // The admin address: metrics and reload, and nothing else.
    let (code, page) = http_get(admin, "/metrics").await.unwrap();
    assert_eq!(code, 200);
    assert!(page.contains("recoil_snapshot_info"), "{page}");
    let (code, body) = http_post(admin, "/admin/reload").await.unwrap();
    assert_eq!(code, 200, "{body}");
    assert!(body.contains("\"changed\":false"), "{body}");
    assert!(body.contains("\"tls\":false"), "{body}");
    assert_eq!(http_get(admin, "/healthz").await.unwrap().0, 404);
    assert_eq!(http_get(admin, "/api/v1/clips").await.unwrap().0, 404);
    s.shutdown().await.unwrap();

    // Off (the default): everything on the one port, as before.
    let s = TestServer::start_with_database(&db, Config::default())
        .await
        .unwrap();
    assert!(s.admin_addr.is_none());
    assert_eq!(http_get(s.addr, "/metrics").await.unwrap().0, 200);
    assert_eq!(http_post(s.addr, "/admin/reload").await.unwrap().0, 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn recoil_serve_reports_both_addresses_and_refuses_a_bad_one() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("small.db");
    small_database(&db).await.unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_recoil"))
        .args([
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--admin-listen",
            "127.0.0.1:0",
            "--db",
        ])
        .arg(&db)
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(child.stderr.take().unwrap()).lines();
    let (mut serving, mut admin) = (None, None);
    while serving.is_none() || admin.is_none() {
        let line = lines.next().expect("serve printed its addresses").unwrap();
        if let Some(a) = line.strip_prefix("recoil: serving gRPC + HTTP on ") {
            serving = Some(a.trim().parse::<std::net::SocketAddr>().unwrap());
        }
        if let Some(a) = line.strip_prefix("recoil: serving /metrics and /admin on ") {
            admin = Some(a.trim().parse::<std::net::SocketAddr>().unwrap());
        }
    }
    let (serving, admin) = (serving.unwrap(), admin.unwrap());
    let readyz = http_get(serving, "/readyz").await;
    let metrics_main = http_get(serving, "/metrics").await;
    let metrics_admin = http_get(admin, "/metrics").await;
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let _ = child.wait();
    assert_eq!(readyz.unwrap().0, 200);
    assert_eq!(metrics_main.unwrap().0, 404);
    let (code, page) = metrics_admin.unwrap();
    assert_eq!(code, 200);
    assert!(page.contains("recoil_"), "{page}");

    // A bad address is a clear configuration error, before anything is served.
    let o = Command::new(env!("CARGO_BIN_EXE_recoil"))
        .args([
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--admin-listen",
            "localhost:metrics",
            "--db",
        ])
        .arg(&db)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("server.admin_listen \"localhost:metrics\" is not an address"),
        "{err}"
    );
}
