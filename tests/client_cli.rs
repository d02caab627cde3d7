//! `recoil client` against a real server on 127.0.0.1:0: a played clip pushed once, with the
//! reply asked for at 30 frames per second (`--frame-rate`), at the ends of the allowed range
//! (10 and 125) and at the clip's own rate; a rate outside the range is refused with the
//! server's reason. A BVH file of a skeleton the database does not hold (Animated Drawings: Z-up,
//! inches, a child) streamed on its own joints (`--bvh`), pushed once and swept (`--sweep`);
//! a broken file refused with its line.

use recoil::server::config::Config;
use recoil::server::testing::{TestServer, small_index};

/// Runs `recoil client --playhead` with `extra` arguments; (exit success, stdout, stderr).
async fn client(url: String, dir: std::path::PathBuf, extra: &[&str]) -> (bool, String, String) {
    let out = dir.join("reaction.bvh").display().to_string();
    let mut args = vec!["--playhead", "--push-at", "1.0", "--out", &out];
    args.extend(extra);
    run(&url, &args).await
}

/// Runs `recoil client --addr URL ARGS`; (exit success, stdout, stderr).
async fn run(url: &str, args: &[&str]) -> (bool, String, String) {
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_recoil"));
    cmd.args(["client", "--addr", url]).args(args);
    tokio::task::spawn_blocking(move || {
        let out = cmd.output().unwrap();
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bvh_of_its_own_skeleton_is_streamed_pushed_and_swept() {
    let s = TestServer::start(small_index().await.unwrap(), Config::default())
        .await
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mocap = recoil::mocap::data_dir().expect("shared mocap folder (set RECOIL_MOCAP_DIR)");
    let walk = mocap.join("animdrawings/walk/walk.bvh");
    let walk = walk.to_str().unwrap();
    let out = dir.path().join("reaction.bvh");
    let out = out.to_str().unwrap();
    // One push, no manifest: the file's unit and up axis are detected as the server's are.
    let (ok, stdout, err) = run(
        &s.url(),
        &["--bvh", walk, "--push-at", "3", "--fast", "--out", out],
    )
    .await;
    assert!(ok, "{stdout}\n{err}");
    assert!(err.contains("0.0254 m per file unit"), "{err}");
    let v: serde_json::Value = serde_json::from_str(&stdout).expect("a JSON summary");
    assert!(v["continuation_frames"].as_u64().unwrap() > 0, "{v}");
    // The reply is written on the file's own joints.
    let sent = recoil::mocap::bvh::read_file(walk).unwrap();
    let got = recoil::mocap::bvh::read_file(out).unwrap();
    assert_eq!(got.skeleton.names, sent.skeleton.names);
    assert_eq!(got.frames() as u64, v["bvh_frames"].as_u64().unwrap());
    // The sweep: 4 directions × 3 strengths, each against the same push reversed.
    let json = dir.path().join("sweep.json");
    let (ok, stdout, err) = run(
        &s.url(),
        &[
            "--bvh",
            walk,
            "--push-at",
            "3",
            "--fast",
            "--sweep",
            "--summary",
            json.to_str().unwrap(),
        ],
    )
    .await;
    assert!(ok, "{stdout}\n{err}");
    eprintln!("{stdout}");
    assert!(stdout.contains("with the force:"), "{stdout}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let cases = v["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 12, "{v}");
    let along = |c: &serde_json::Value| c["along_reversed_m"].as_f64().unwrap();
    for c in cases {
        assert!(along(c) > 0.0, "not moved by its force: {c}");
    }
    // A stronger push from the same side moves the body further.
    for d in ["front", "back", "left", "right"] {
        let of = |st: &str| {
            along(
                cases
                    .iter()
                    .find(|c| c["direction"] == d && c["strength"] == st)
                    .unwrap(),
            )
        };
        assert!(
            of("c") > of("a"),
            "{d}: C {} against A {}",
            of("c"),
            of("a")
        );
    }
    // A broken file is refused with its line, and nothing is sent.
    let bad = dir.path().join("bad.bvh");
    let text = std::fs::read_to_string(walk).unwrap();
    std::fs::write(&bad, text.replacen("CHANNELS 6", "CHANNELS six", 1)).unwrap();
    let (ok, _, err) = run(&s.url(), &["--bvh", bad.to_str().unwrap(), "--fast"]).await;
    assert!(!ok);
    assert!(err.contains("bad.bvh: line "), "{err}");
    s.shutdown().await.unwrap();
}
