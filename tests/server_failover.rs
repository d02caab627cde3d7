//! Failover behind a real nginx (Debian's nginx-light, as `.ci/run` installs it): two
//! `recoil serve` processes on 127.0.0.1 behind nginx's gRPC proxy (least_conn, as in
//! docker/nginx.conf); sessions spread over both; one replica is killed (SIGKILL). Its sessions
//! end with an error, the other replica's sessions go on without one, and every lost session
//! re-opened through nginx is served by the survivor. Then three replicas, one drained
//! (SIGTERM) while every session's reaction is streaming: each reaction arrives whole, the
//! drained replica's sessions then end with a retryable status and re-open on the other two,
//! and the others see no error. Skipped, saying so, when nginx is absent.

use std::io::BufRead as _;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use recoil::server::client::{self, SessionClient, pose_of};
use recoil::server::proto as pb;
use recoil::server::proto::client_message::Msg as In;
use recoil::server::testing::{http_get, metric, small_database, small_index_no_db};

const NGINX: &str = "/usr/sbin/nginx";
const SESSIONS: usize = 6;

/// A child process killed when dropped.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn serve(db: &Path) -> (Proc, SocketAddr) {
    serve_with(db, &[])
}

fn serve_with(db: &Path, env: &[(&str, &str)]) -> (Proc, SocketAddr) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_recoil"))
        .args(["serve", "--listen", "127.0.0.1:0", "--db"])
        .arg(db)
        .envs(env.iter().copied())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(child.stderr.take().unwrap()).lines();
    let addr = loop {
        let line = lines.next().expect("serve printed its address").unwrap();
        if let Some(a) = line.strip_prefix("recoil: serving gRPC + HTTP on ") {
            break a.trim().parse().unwrap();
        }
    };
    // Keep reading its log so the pipe never fills.
    std::thread::spawn(move || for _ in lines {});
    (Proc(child), addr)
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// nginx as an unprivileged foreground process, everything under `dir`.
fn nginx(dir: &Path, replicas: &[SocketAddr]) -> (Proc, u16) {
    let port = free_port();
    let servers: String = replicas
        .iter()
        .map(|a| format!("    server {a} max_fails=1 fail_timeout=5s;\n"))
        .collect();
    let d = dir.display();
    let conf = format!(
        "daemon off;\nmaster_process off;\npid {d}/nginx.pid;\nerror_log {d}/error.log;\n\
         events {{}}\nhttp {{\n  access_log off;\n  client_body_temp_path {d}/body;\n  \
         proxy_temp_path {d}/proxy;\n  fastcgi_temp_path {d}/fastcgi;\n  uwsgi_temp_path {d}/uwsgi;\n  \
         scgi_temp_path {d}/scgi;\n  upstream recoil {{\n    least_conn;\n{servers}  }}\n  \
         server {{\n    listen 127.0.0.1:{port} http2;\n    grpc_read_timeout 1h;\n    \
         grpc_send_timeout 1h;\n    grpc_next_upstream error timeout;\n    \
         location / {{ grpc_pass grpc://recoil; }}\n  }}\n}}\n"
    );
    let file = dir.join("nginx.conf");
    std::fs::write(&file, conf).unwrap();
    let child = Command::new(NGINX)
        .arg("-p")
        .arg(dir)
        .arg("-c")
        .arg(&file)
        .arg("-e")
        .arg(dir.join("error.log"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    (Proc(child), port)
}

async fn active(addr: SocketAddr) -> f64 {
    metric(
        &http_get(addr, "/metrics").await.unwrap().1,
        "recoil_sessions_active",
    )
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

/// Opens a session, streams a pose and pushes once; the reaction's continuation length.
async fn serve_one(
    c: &mut client::RecoilClient,
    open: &pb::Open,
    pose: &pb::Pose,
    id: u64,
) -> Result<(SessionClient, usize), tonic::Status> {
    let (mut s, _) = SessionClient::open(c, open.clone()).await?;
    s.send(In::Pose(pose.clone())).await;
    s.send(push(id)).await;
    let n = s.reaction(id).await?.continuation.len();
    Ok((s, n))
}

/// A client through nginx on `port`, once nginx accepts.
async fn through(dir: &Path, port: u16) -> client::RecoilClient {
    let url = format!("http://127.0.0.1:{port}");
    for _ in 0..500 {
        match client::connect(&url).await {
            Ok(ch) => return ch,
            Err(_) => tokio::time::sleep(Duration::from_millis(10)).await,
        }
    }
    let log = std::fs::read_to_string(dir.join("error.log")).unwrap_or_default();
    panic!("nginx does not accept on {port}; its log:\n{log}");
}

/// The open message and a streamed pose for the small database's first clip.
fn open_and_pose(pacing: pb::Pacing) -> (pb::Open, pb::Pose) {
    let index = small_index_no_db().unwrap();
    let rec = &index.clips[0];
    let open = pb::Open {
        topology: rec.topology.clone(),
        mass: 70.0,
        height: 1.75,
        pacing: pacing as i32,
        skeleton: None,
        ..Default::default()
    };
    (open, pose_of(&rec.clip, 5, 0.0))
}

/// Re-opens `n` lost sessions through nginx (bounded retries); each must be served.
async fn reopen(c: &mut client::RecoilClient, open: &pb::Open, pose: &pb::Pose, n: usize) {
    for i in 0..n {
        let mut served = false;
        for _ in 0..20 {
            if let Ok((_, k)) = serve_one(c, open, pose, 200 + i as u64).await {
                served = k > 0;
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        assert!(served, "a lost session could not re-open");
    }
}

/// A folder holding the small database, or `None` (saying SKIPPED) when nginx is absent.
async fn with_nginx() -> Option<(tempfile::TempDir, PathBuf)> {
    if !Path::new(NGINX).exists() {
        eprintln!("SKIPPED: {NGINX} is not installed (apt-get install nginx-light; .ci/run does)");
        return None;
    }
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("recoil.db");
    small_database(&db).await.unwrap();
    Some((dir, db))
}

/// Pushes every session once (event ids from `first`) and reads its reaction: the continuation
/// length, or the status the session ended with.
async fn push_each(
    sessions: &mut [SessionClient],
    first: u64,
) -> Vec<Result<usize, tonic::Status>> {
    let mut out = Vec::new();
    for (i, s) in sessions.iter_mut().enumerate() {
        let id = first + i as u64;
        s.send(push(id)).await;
        out.push(s.reaction(id).await.map(|r| r.continuation.len()));
    }
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_replica_loses_only_its_sessions_and_they_reopen_on_the_other() {
    let Some((dir, db)) = with_nginx().await else {
        return;
    };
    let (a, addr_a) = serve(&db);
    let (_b, addr_b) = serve(&db);
    let (_nginx, port) = nginx(dir.path(), &[addr_a, addr_b]);
    let mut c = through(dir.path(), port).await;
    let (open, pose) = open_and_pose(pb::Pacing::AsFastAsPossible);
    let mut sessions = Vec::new();
    for i in 0..SESSIONS {
        let (s, n) = serve_one(&mut c, &open, &pose, i as u64).await.unwrap();
        assert!(n > 0);
        sessions.push(s);
    }
    let (on_a, on_b) = (active(addr_a).await, active(addr_b).await);
    assert_eq!(on_a + on_b, SESSIONS as f64);
    assert!(
        on_a > 0.0 && on_b > 0.0,
        "least_conn spreads them: {on_a} / {on_b}"
    );

    let killed = Instant::now();
    drop(a); // SIGKILL
    let (mut lost, mut kept, mut codes) = (0, 0, Vec::new());
    for r in push_each(&mut sessions, 100).await {
        match r {
            Ok(n) => {
                assert!(n > 0);
                kept += 1;
            }
            Err(st) => {
                assert!(
                    client::retryable(&st),
                    "a lost session can be re-opened: {st:?}"
                );
                codes.push(format!("{:?}: {}", st.code(), st.message()));
                lost += 1;
            }
        }
    }
    assert_eq!(kept as f64, on_b, "the survivor's sessions see no error");
    assert_eq!(
        lost as f64, on_a,
        "the killed replica's sessions end: {codes:?}"
    );
    // Each lost session re-opens through nginx (bounded retries) and is served.
    reopen(&mut c, &open, &pose, lost).await;
    eprintln!(
        "failover: {lost} sessions lost ({codes:?}), {kept} kept; all lost ones re-opened and \
         served {:?} after the kill",
        killed.elapsed()
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_drained_replica_answers_every_push_before_its_sessions_move_to_the_others() {
    let Some((dir, db)) = with_nginx().await else {
        return;
    };
    let env = [("RECOIL_SERVER__SHUTDOWN_GRACE", "10")];
    let (mut a, addr_a) = serve_with(&db, &env);
    let (_b, addr_b) = serve_with(&db, &env);
    let (_c, addr_c) = serve_with(&db, &env);
    let (_nginx, port) = nginx(dir.path(), &[addr_a, addr_b, addr_c]);
    let mut c = through(dir.path(), port).await;
    // Paced at the frame rate: a reaction takes about two seconds to stream.
    let (open, pose) = open_and_pose(pb::Pacing::RealTime);
    let mut sessions = Vec::new();
    for _ in 0..SESSIONS {
        let (s, _) = SessionClient::open(&mut c, open.clone()).await.unwrap();
        s.send(In::Pose(pose.clone())).await;
        sessions.push(s);
    }
    let on = [
        active(addr_a).await,
        active(addr_b).await,
        active(addr_c).await,
    ];
    assert_eq!(on.iter().sum::<f64>(), SESSIONS as f64);
    assert!(
        on.iter().all(|&n| n > 0.0),
        "least_conn spreads them: {on:?}"
    );

    // Every session's reaction is streaming when the drain starts.
    let mut frames = vec![0usize; SESSIONS];
    for (i, s) in sessions.iter_mut().enumerate() {
        s.send(push(i as u64)).await;
    }
    for (i, s) in sessions.iter_mut().enumerate() {
        loop {
            match s.next().await.unwrap() {
                Some(pb::server_message::Msg::Continuation(f)) if f.event_id == i as u64 => {
                    assert!(!f.last, "a paced reaction is still streaming");
                    frames[i] = f.poses.len();
                    break;
                }
                Some(_) => {}
                None => panic!("session {i} ended before its reaction"),
            }
        }
    }
    let pid = a.0.id().to_string();
    let term = Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    assert!(term.success());

    // No reply is lost: every reaction, on the drained replica too, streams to its last frame.
    for (i, s) in sessions.iter_mut().enumerate() {
        let rest = s.reaction(i as u64).await.unwrap_or_else(|st| {
            panic!("session {i} lost the rest of its reaction in the drain: {st:?}")
        });
        frames[i] += rest.continuation.len();
    }
    assert!(
        frames.iter().all(|&n| n == frames[0] && n > 1),
        "whole reactions: {frames:?}"
    );
    // Then the drained replica's sessions end, retryably; the others go on.
    let (mut moved, mut kept) = (0, 0);
    for r in push_each(&mut sessions, 100).await {
        match r {
            Ok(n) => {
                assert!(n > 0);
                kept += 1;
            }
            Err(st) => {
                assert_eq!(st.code(), tonic::Code::Unavailable, "{st:?}");
                assert!(client::retryable(&st), "{st:?}");
                moved += 1;
            }
        }
    }
    assert_eq!(moved as f64, on[0], "the drained replica's sessions end");
    assert_eq!(kept as f64, on[1] + on[2], "the others see no error");
    // The drained replica exits cleanly once its streams have closed.
    let mut exited = None;
    for _ in 0..200 {
        if let Some(st) = a.0.try_wait().unwrap() {
            exited = Some(st);
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let exited = exited.expect("the drained replica exited within 10 s");
    assert!(exited.success(), "drained replica: {exited:?}");
    // The moved sessions re-open, on the other two.
    reopen(&mut c, &open, &pose, moved).await;
}
