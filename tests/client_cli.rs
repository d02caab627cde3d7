//! `recoil client` against a real server on 127.0.0.1:0: a played clip pushed once, with the
//! reply asked for at 30 frames per second (`--frame-rate`), at the ends of the allowed range
//! (10 and 125) and at the clip's own rate; a rate outside the range is refused with the
//! server's reason.

use recoil::server::config::Config;
use recoil::server::testing::{TestServer, small_index};

/// Runs `recoil client --playhead` with `extra` arguments; (exit success, stdout, stderr).
async fn client(url: String, dir: std::path::PathBuf, extra: &[&str]) -> (bool, String, String) {
    let extra: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
    tokio::task::spawn_blocking(move || {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_recoil"))
            .args(["client", "--addr", &url, "--playhead", "--push-at", "1.0"])
            .arg("--out")
            .arg(dir.join("reaction.bvh"))
            .args(&extra)
            .output()
            .unwrap();
        (
            out.status.success(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    })
    .await
    .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_played_clip_is_answered_at_the_rate_the_client_asks_for() {
    let s = TestServer::start(small_index().await.unwrap(), Config::default())
        .await
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let frame_time = |stdout: &str| -> f64 {
        let v: serde_json::Value = serde_json::from_str(stdout).expect("a JSON summary");
        assert!(v["continuation_frames"].as_u64().unwrap() > 0, "{v}");
        v["reply_frame_time_s"].as_f64().unwrap()
    };
    let (ok, out, err) = client(s.url(), dir.path().into(), &[]).await;
    assert!(ok, "{out}\n{err}");
    let own = frame_time(&out);
    let (ok, out, err) = client(s.url(), dir.path().into(), &["--frame-rate", "30"]).await;
    assert!(ok, "{out}\n{err}");
    let asked = frame_time(&out);
    assert!(
        (asked - 1.0 / 30.0).abs() < 1e-4,
        "asked for 30/s, got {asked} s apart"
    );
    assert!(
        own < asked - 1e-3,
        "the clip's own rate ({own} s) is not 30/s here"
    );
    // The ends of the range are allowed; past them, refused with the reason.
    for rate in ["10", "125"] {
        let (ok, out, err) = client(s.url(), dir.path().into(), &["--frame-rate", rate]).await;
        assert!(ok, "--frame-rate {rate}: {out}\n{err}");
        let ft = frame_time(&out);
        let want = 1.0 / rate.parse::<f64>().unwrap();
        assert!(
            (ft - want).abs() < 1e-4,
            "asked for {rate}/s, got {ft} s apart"
        );
    }
    let (ok, out, err) = client(s.url(), dir.path().into(), &["--frame-rate", "500"]).await;
    assert!(!ok, "a rate of 500/s was accepted: {out}");
    assert!(err.contains("frame_rate"), "{err}");
}
