//! The database as an artifact: `recoil db snapshot` makes a consistent copy and its hash; a
//! running server reloads a new snapshot (`POST /admin/reload`, SIGHUP) while a session
//! streams — the session goes on, on the database it opened on; new sessions see the new one;
//! `/readyz` and `/metrics` name the hash; a bad file is refused and the old one goes on.

use std::io::BufRead as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use recoil::server::client::{self, SessionClient, pose_of};
use recoil::server::config::Config;
use recoil::server::proto as pb;
use recoil::server::proto::client_message::Msg as In;
use recoil::server::proto::server_message::Msg as Out;
use recoil::server::testing::{
    TestServer, database_of, http_get, http_post, small_database, small_files,
};
use recoil::store::snapshot::{file_sha256, sidecar};
use tonic::Code;

/// Makes snapshot `out` (+ its .sha256) of a database of the first `n` small clips, through
/// the store's `VACUUM INTO`; returns its hash.
async fn snapshot_of(dir: &Path, n: usize, out: &str) -> (PathBuf, String) {
    let live = dir.join(format!("live-{n}.db"));
    if n == 3 {
        small_database(&live).await.unwrap();
    } else {
        database_of(&live, small_files().unwrap()[..n].to_vec())
            .await
            .unwrap();
    }
    let pool = recoil::store::open(&live).await.unwrap();
    let out = dir.join(out);
    let hash = recoil::store::snapshot::snapshot(&pool, &out)
        .await
        .unwrap();
    pool.close().await;
    (out, hash)
}

/// Puts `from` (and its .sha256, when it has one) at `to` the way an operator should: copied
/// beside, then renamed over.
fn install(from: &Path, to: &Path) {
    let tmp = to.with_extension("incoming");
    std::fs::copy(from, &tmp).unwrap();
    let _ = std::fs::remove_file(sidecar(to));
    if sidecar(from).exists() {
        std::fs::copy(sidecar(from), sidecar(to)).unwrap();
    }
    std::fs::rename(&tmp, to).unwrap();
}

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
        pb::Exertion::Waist,
        [0.0, 0.0, 150.0],
        pb::ForceFrame::World,
        0.1,
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_snapshot_is_consistent_and_hashed() {
    let dir = tempfile::tempdir().unwrap();
    let (snap, hash) = snapshot_of(dir.path(), 3, "snap.db").await;
    assert_eq!(file_sha256(&snap).unwrap(), hash);
    let side = std::fs::read_to_string(sidecar(&snap)).unwrap();
    assert_eq!(side, format!("{hash}  snap.db\n"));
    // The copy is a whole database on its own.
    let pool = recoil::store::open(&snap).await.unwrap();
    let index = recoil::store::load_index(&pool).await.unwrap();
    pool.close().await;
    assert_eq!(index.clips.len(), 3);
    assert_eq!(
        file_sha256(&snap).unwrap(),
        hash,
        "serving a snapshot leaves its bytes alone"
    );
    // An existing file is not overwritten.
    let live = dir.path().join("live-3.db");
    let pool = recoil::store::open(&live).await.unwrap();
    let e = recoil::store::snapshot::snapshot(&pool, &snap)
        .await
        .unwrap_err();
    pool.close().await;
    assert!(e.to_string().contains("already exists"), "{e}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reload_while_a_session_streams() {
    let dir = tempfile::tempdir().unwrap();
    let (a, hash_a) = snapshot_of(dir.path(), 3, "a.db").await;
    let (b, hash_b) = snapshot_of(dir.path(), 2, "b.db").await;
    assert_ne!(hash_a, hash_b);
    let served = dir.path().join("served.db");
    install(&a, &served);
    let s = TestServer::start_with_database(&served, Config::default())
        .await
        .unwrap();
    let (code, body) = http_get(s.addr, "/readyz").await.unwrap();
    assert_eq!(code, 200);
    assert!(body.contains(&hash_a), "{body}");

    let index = s.index.load();
    let jump = index
        .clips
        .iter()
        .find(|c| c.name == "02_04")
        .expect("the jump clip")
        .clone();
    let walk = &index.clips[0];
    let mut grpc = client::connect(&s.url()).await.unwrap();
    let (mut old, _) = SessionClient::open(&mut grpc, open(&walk.topology, pb::Pacing::RealTime))
        .await
        .unwrap();
    old.send(In::Pose(pose_of(&walk.clip, 5, 0.0))).await;
    old.send(push(1)).await;
    // The session is streaming its continuation when the new database arrives.
    let mut frames = 0;
    while frames == 0 {
        if let Some(Out::Continuation(c)) = old.next().await.unwrap() {
            frames += c.poses.len();
        }
    }
    install(&b, &served);
    let (code, body) = http_post(s.addr, "/admin/reload").await.unwrap();
    assert_eq!(code, 200, "{body}");
    let r: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert_eq!(r["sha256"], hash_b.as_str());
    assert_eq!(r["previous"], hash_a.as_str());
    assert_eq!(r["changed"], true);
    assert_eq!(r["clips"], 2);

    // The old session finishes its continuation, then goes on on the database it opened on:
    // the jump clip, which the new one lacks, is still a clip to it.
    loop {
        match old.next().await.expect("no error across the reload") {
            Some(Out::Continuation(c)) if c.last => break,
            Some(_) => continue,
            None => panic!("the session ended"),
        }
    }
    old.send(In::Playhead(pb::Playhead {
        clip_id: jump.id,
        time: 0.5,
        frame_rate: 0.0,
    }))
    .await;
    old.send(push(2)).await;
    assert!(!old.reaction(2).await.unwrap().continuation.is_empty());

    // New calls and sessions see the new database.
    let clips = grpc
        .list_clips(pb::ListClipsRequest::default())
        .await
        .unwrap()
        .into_inner()
        .clips;
    assert_eq!(clips.len(), 2);
    let (mut new, _) = SessionClient::open(
        &mut grpc,
        open(&walk.topology, pb::Pacing::AsFastAsPossible),
    )
    .await
    .unwrap();
    new.send(In::Playhead(pb::Playhead {
        clip_id: jump.id,
        time: 0.5,
        frame_rate: 0.0,
    }))
    .await;
    let st = new.finish().await.unwrap_err();
    assert_eq!(st.code(), Code::InvalidArgument, "{st:?}");
    assert!(
        st.message().contains("not a clip of the database"),
        "{st:?}"
    );

    let (_, body) = http_get(s.addr, "/readyz").await.unwrap();
    assert!(body.contains(&hash_b), "{body}");
    let (_, page) = http_get(s.addr, "/metrics").await.unwrap();
    assert!(
        page.contains(&format!("recoil_snapshot_info{{sha256=\"{hash_b}\"}} 1")),
        "{page}"
    );

    // A file that does not match its .sha256 is refused; so is one that is no database. The
    // server goes on serving b.
    install(&a, &served);
    std::fs::write(sidecar(&served), format!("{hash_b}  served.db\n")).unwrap();
    let (code, body) = http_post(s.addr, "/admin/reload").await.unwrap();
    assert_eq!(code, 422, "{body}");
    assert!(body.contains("refusing"), "{body}");
    std::fs::write(dir.path().join("junk"), b"not a database").unwrap();
    install(&dir.path().join("junk"), &served);
    let (code, body) = http_post(s.addr, "/admin/reload").await.unwrap();
    assert_eq!(code, 422, "{body}");
    assert_eq!(s.handle.snapshot().sha256, hash_b);
    // The old session is still fine.
    old.send(push(3)).await;
    assert!(!old.reaction(3).await.unwrap().continuation.is_empty());
}

/// `recoil db snapshot` through the binary, and `recoil serve` reloading on SIGHUP.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_cli_makes_snapshots_and_serve_reloads_on_sighup() {
    let dir = tempfile::tempdir().unwrap();
    let live = dir.path().join("live.db");
    small_database(&live).await.unwrap();
    let out = dir.path().join("cli.db");
    let o = Command::new(env!("CARGO_BIN_EXE_recoil"))
        .args(["db", "snapshot", "--db"])
        .arg(&live)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let printed = String::from_utf8_lossy(&o.stdout);
    let hash = file_sha256(&out).unwrap();
    assert!(printed.starts_with(&hash), "{printed}");
    assert!(sidecar(&out).exists());

    let (b, hash_b) = snapshot_of(dir.path(), 2, "b.db").await;
    let served = dir.path().join("served.db");
    install(&out, &served);
    let mut child = Command::new(env!("CARGO_BIN_EXE_recoil"))
        .args(["serve", "--listen", "127.0.0.1:0", "--db"])
        .arg(&served)
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(child.stderr.take().unwrap()).lines();
    let addr: std::net::SocketAddr = loop {
        let line = lines.next().expect("serve printed its address").unwrap();
        if let Some(a) = line.strip_prefix("recoil: serving gRPC + HTTP on ") {
            break a.trim().parse().unwrap();
        }
    };
    let (_, body) = http_get(addr, "/readyz").await.unwrap();
    assert!(body.contains(&hash), "{body}");
    install(&b, &served);
    let pid = child.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-HUP", &pid])
            .status()
            .unwrap()
            .success()
    );
    let mut seen = String::new();
    for _ in 0..1000 {
        seen = http_get(addr, "/readyz").await.unwrap().1;
        if seen.contains(&hash_b) {
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let _ = Command::new("kill").args(["-TERM", &pid]).status();
    let _ = child.wait();
    assert!(seen.contains(&hash_b), "SIGHUP did not reload: {seen}");
}
