//! A client no one on the team wrote: Python grpcio stubs generated from proto/ at test time
//! (tests/python/session_client.py installs grpcio + grpcio-tools into a venv when missing)
//! run a session against a real server and check the reply.

use std::process::Command;

use recoil::server::config::Config;
use recoil::server::testing::{TestServer, small_index};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn python_grpcio_client_runs_a_session() {
    if Command::new("python3").arg("--version").output().is_err() {
        eprintln!("SKIPPED: python3 is not installed, so the Python grpcio client cannot run");
        return;
    }
    let s = TestServer::start(small_index().await.unwrap(), Config::default())
        .await
        .unwrap();
    let root = env!("CARGO_MANIFEST_DIR");
    let venv = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("pyvenv");
    let addr = s.addr.to_string();
    let out = tokio::task::spawn_blocking(move || {
        Command::new("python3")
            .arg(format!("{root}/tests/python/session_client.py"))
            .args(["--addr", &addr, "--proto-dir", &format!("{root}/proto")])
            .env("RECOIL_PY_VENV", venv)
            .output()
            .expect("python3 runs")
    })
    .await
    .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "python client failed:\n{stdout}\n{stderr}"
    );
    let summary: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert!(
        summary["continuation_frames"].as_u64().unwrap() > 0,
        "{summary}"
    );
    assert!(
        summary["predicted_frames"].as_u64().unwrap() > 0,
        "{summary}"
    );
    assert_eq!(summary["failures"], serde_json::json!([]), "{summary}");
}
