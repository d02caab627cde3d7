//! The viewer page in real headless Chromium: `recoil serve` on 127.0.0.1:0 over the small
//! database, then tests/browser/viewer.py (Playwright, pointed at the system Chromium) loads the
//! page (auth on: without a token it must show its token form, with one it works), plays a
//! clip, pushes and checks the reply, the canvas and the plots; then gives the page a capture of
//! another skeleton family (Z-up, inches) and checks it plays and is pushed on its own skeleton. It prints the
//! measured draw rate and push latency; nothing here asserts a time.
//!
//! Without Chromium or python3 the test says SKIPPED and passes, except under CI (`CI` set),
//! where `.ci/run` installs both and a missing one is a failure. `RECOIL_SCREENSHOTS=DIR` saves
//! the before/after screenshots there (docs/ holds the committed ones).

use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

const CHROMIUM: &str = "/usr/bin/chromium";

/// Kills the server when the test ends, however it ends.
struct Serve(Child);

impl Drop for Serve {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `recoil serve` on port 0 over `db`, tokens from `tokens`; its address, from its log
/// (bounded wait).
fn serve(db: &Path, dir: &Path, tokens: &Path) -> (Serve, SocketAddr) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_recoil"))
        .current_dir(dir)
        .env("RECOIL_AUTH__TOKENS_FILE", tokens)
        .args(["serve", "--listen", "127.0.0.1:0", "--db"])
        .arg(db)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("recoil serve starts");
    let (tx, rx) = mpsc::channel();
    let stderr = child.stderr.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let server = Serve(child);
    let mut log = Vec::new();
    loop {
        match rx.recv_timeout(Duration::from_secs(120)) {
            Ok(line) => {
                if let Some(a) = line.strip_prefix("recoil: serving gRPC + HTTP on ") {
                    return (server, a.trim().parse().unwrap());
                }
                log.push(line);
            }
            Err(e) => panic!("no serving line ({e}); log:\n{}", log.join("\n")),
        }
    }
}

fn missing_tools() -> Option<String> {
    if !Path::new(CHROMIUM).exists() {
        return Some(format!("no Chromium at {CHROMIUM}"));
    }
    if Command::new("python3").arg("--version").output().is_err() {
        return Some("python3 is not installed".into());
    }
    None
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_viewer_plays_a_clip_and_draws_a_push_in_chromium() {
    if let Some(why) = missing_tools() {
        assert!(
            std::env::var_os("CI").is_none(),
            "{why}: .ci/run installs it"
        );
        eprintln!("SKIPPED: {why}, so the browser test cannot run");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("small.db");
    recoil::server::testing::small_database(&db).await.unwrap();
    // Auth on, as a deployed server has it: the page must ask for a token and then use it.
    let (token, line) = recoil::server::auth::new_token("viewer", 0);
    let tokens = dir.path().join("tokens");
    std::fs::write(&tokens, format!("{line}\n")).unwrap();
    let (_server, addr) = serve(&db, dir.path(), &tokens);
    let root = env!("CARGO_MANIFEST_DIR");
    let venv = std::env::var_os("RECOIL_BROWSER_VENV")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_TARGET_TMPDIR")).join("browser-venv"));
    let shots = std::env::var("RECOIL_SCREENSHOTS").ok();
    let own = recoil::mocap::data_dir()
        .expect("shared mocap (set RECOIL_MOCAP_DIR)")
        .join("animdrawings/walk/walk.bvh");
    let out = tokio::task::spawn_blocking(move || {
        let mut cmd = Command::new("python3");
        cmd.arg(format!("{root}/tests/browser/viewer.py"))
            .args(["--url", &format!("http://{addr}"), "--token", &token])
            .arg("--own-bvh")
            .arg(&own)
            .env("RECOIL_PY_VENV", venv);
        if let Some(s) = shots {
            cmd.args(["--screenshots", &s]);
        }
        cmd.output().expect("python3 runs")
    })
    .await
    .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "browser test failed:\n{stdout}\n{stderr}"
    );
    let last = stdout.lines().last().expect("a summary line");
    let summary: serde_json::Value = serde_json::from_str(last).unwrap();
    // The measured figures, for the log (no timed assertion).
    println!(
        "viewer: {} frames/s drawn at {} of full resolution (worst gap {} ms); push -> first message {} ms, first drawn \
         {} ms; second push {} ms, {} ms (server share {} ms)",
        summary["fps"],
        summary["resolution"],
        summary["worst_frame_gap_ms"],
        summary["push_to_first_message_ms"],
        summary["push_to_first_drawn_ms"],
        summary["second_push_to_first_message_ms"],
        summary["second_push_to_first_drawn_ms"],
        summary["second_push_server_ms"]
    );
    assert_eq!(summary["failures"], serde_json::json!([]), "{summary}");
    assert!(
        summary["reply"]["predicted"].as_u64().unwrap() > 0,
        "{summary}"
    );
    assert!(
        summary["reply"]["continuation"].as_u64().unwrap() > 0,
        "{summary}"
    );
    assert!(summary["plots"]["bars"].as_u64().unwrap() > 0, "{summary}");
    // The own capture's reply is on the file's skeleton (the script checks each frame).
    let own = &summary["own_capture"];
    assert!(own["continuation"].as_u64().unwrap() > 0, "{summary}");
    assert!(own["joints"].as_u64().unwrap() > 0, "{summary}");
}
