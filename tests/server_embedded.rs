//! The README's first command on a fresh machine: `recoil serve` with no database builds the
//! sample (the shared captures plus the sample push simulation), then serves; SIGTERM stops it
//! cleanly.

use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use recoil::server::testing::http_get;

#[tokio::test]
async fn serve_builds_the_sample_database_on_first_start() {
    let mocap = recoil::mocap::data_dir().expect("shared mocap (set RECOIL_MOCAP_DIR)");
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("recoil.db");
    let mut child = Command::new(env!("CARGO_BIN_EXE_recoil"))
        .current_dir(dir.path())
        .args(["serve", "--listen", "127.0.0.1:0", "--db"])
        .arg(&db)
        .arg("--mocap-dir")
        .arg(&mocap)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The address it serves on, from its log (bounded wait: the build takes seconds).
    let (tx, rx) = mpsc::channel();
    let stderr = child.stderr.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let mut log = Vec::new();
    let addr: SocketAddr = loop {
        match rx.recv_timeout(Duration::from_secs(300)) {
            Ok(line) => {
                if let Some(a) = line.strip_prefix("recoil: serving gRPC + HTTP on ") {
                    break a.trim().parse().unwrap();
                }
                log.push(line);
            }
            Err(e) => {
                let _ = child.kill();
                panic!("no serving line ({e}); log:\n{}", log.join("\n"));
            }
        }
    };
    let log = log.join("\n");
    assert!(log.contains("building the sample"), "{log}");
    assert!(log.contains("simulating the sample pushes"), "{log}");

    let (code, body) = http_get(addr, "/readyz").await.unwrap();
    assert_eq!(code, 200, "{body}");
    let (code, body) = http_get(addr, "/api/v1/clips").await.unwrap();
    assert_eq!(code, 200, "{body}");
    let clips: serde_json::Value = serde_json::from_str(&body).unwrap();
    let clips = clips
        .as_array()
        .or_else(|| clips["clips"].as_array())
        .expect("a list of clips")
        .clone();
    // The 56 shared captures and the 288 simulated windows.
    assert_eq!(clips.len(), 56 + 288, "{} clips", clips.len());
    assert!(db.exists() && dir.path().join("recoil.db.sim/manifest.toml").exists());

    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
}
