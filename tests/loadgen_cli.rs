//! `recoil loadgen` against a real server on 127.0.0.1:0: a short bounded run streaming a client
//! skeleton of its own, then the same load against the plain baseline server it starts itself,
//! with the side-by-side table.

use recoil::server::config::Config;
use recoil::server::testing::{TestServer, small_index};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn loadgen_with_a_client_skeleton_versus_the_baseline() {
    let s = TestServer::start(small_index().await.unwrap(), Config::default())
        .await
        .unwrap();
    let walk = recoil::mocap::data_dir()
        .expect("shared mocap data")
        .join("animdrawings/walk/walking.bvh");
    let url = s.url();
    let out = tokio::task::spawn_blocking(move || {
        std::process::Command::new(env!("CARGO_BIN_EXE_recoil"))
            .args([
                "loadgen",
                "--addr",
                &url,
                "--sessions",
                "8",
                "--duration",
                "2",
            ])
            .args([
                "--ramp",
                "0.5",
                "--perturb-every",
                "0.5",
                "--versus-baseline",
            ])
            .arg("--skeleton")
            .arg(&walk)
            .arg("--server-pid")
            .arg(std::process::id().to_string())
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Both runs answered every push, with no errors.
    assert_eq!(text.matches("errors: 0").count(), 2, "{text}");
    let answered: Vec<u64> = text
        .lines()
        .filter_map(|l| l.split("answered: ").nth(1))
        .map(|r| r.split(';').next().unwrap().trim().parse().unwrap())
        .collect();
    assert_eq!(answered.len(), 2, "{text}");
    assert!(answered.iter().all(|&n| n >= 8), "{answered:?}");
    assert!(text.contains("(its own skeleton)"), "{text}");
    // The baseline was sent the very frames recoil was (not a canned clip of its own).
    let clips: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with("loadgen: "))
        .filter_map(|l| l.rsplit(", clip ").next())
        .collect();
    assert_eq!(clips.len(), 2, "{text}");
    assert_eq!(clips[0], clips[1], "{text}");
    // The comparison table: latency and CPU rows with a ratio each.
    for row in [
        "| push -> predicted p99 |",
        "| push -> first continuation p99 |",
        "| server CPU per second of load |",
    ] {
        let line = text
            .lines()
            .find(|l| l.starts_with(row))
            .unwrap_or_else(|| panic!("{row} missing:\n{text}"));
        assert!(line.trim_end().ends_with("x |"), "{line}");
    }
}

/// `recoil loadgen --soak` with a report every second, over TLS with a bearer token: a few
/// sessions for a few seconds. Each report names the server's RSS, the sessions open, the
/// pushes answered and their p99 over that second, and the errors (none).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn soak_reports_every_interval_over_tls_with_a_token() {
    use rcgen::{BasicConstraints, CertificateParams, IsCa, KeyPair};
    let dir = tempfile::tempdir().unwrap();
    let ca_key = KeyPair::generate().unwrap();
    let mut ca = CertificateParams::new(Vec::<String>::new()).unwrap();
    ca.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    let ca = ca.self_signed(&ca_key).unwrap();
    let key = KeyPair::generate().unwrap();
    let leaf = CertificateParams::new(vec!["localhost".to_string()])
        .unwrap()
        .signed_by(&key, &ca, &ca_key)
        .unwrap();
    let path = |n: &str| dir.path().join(n);
    std::fs::write(path("ca.pem"), ca.pem()).unwrap();
    std::fs::write(path("cert.pem"), leaf.pem()).unwrap();
    std::fs::write(path("key.pem"), key.serialize_pem()).unwrap();
    let (token, line) = recoil::server::auth::new_token("soak", 0);
    std::fs::write(path("tokens"), format!("{line}\n")).unwrap();
    let mut c = Config::default();
    c.tls.cert = path("cert.pem");
    c.tls.key = path("key.pem");
    c.auth.tokens_file = path("tokens");
    let s = TestServer::start(small_index().await.unwrap(), c)
        .await
        .unwrap();
    let url = format!("https://localhost:{}", s.addr.port());
    let ca_file = path("ca.pem");
    let out = tokio::task::spawn_blocking(move || {
        std::process::Command::new(env!("CARGO_BIN_EXE_recoil"))
            .args(["loadgen", "--soak", "--report-every", "1", "--addr", &url])
            .args(["--sessions", "4", "--duration", "3", "--ramp", "0.5"])
            .args(["--perturb-every", "0.5", "--ca"])
            .arg(&ca_file)
            .arg("--server-pid")
            .arg(std::process::id().to_string())
            .env("RECOIL_TOKEN", &token)
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Report rows: | n | at s | RSS MiB | open | answered | p50 | p99 | errors | errors total |
    let rows: Vec<Vec<String>> = text
        .lines()
        .filter(|l| {
            l.starts_with("| ")
                && l.split('|')
                    .nth(1)
                    .is_some_and(|c| c.trim().parse::<u64>().is_ok())
        })
        .map(|l| {
            l.split('|')
                .map(|c| c.trim().to_string())
                .filter(|c| !c.is_empty())
                .collect()
        })
        .collect();
    assert!(rows.len() >= 3, "fewer than 3 reports in 3.5 s:\n{text}");
    for r in &rows {
        assert_eq!(r.len(), 9, "{r:?}");
        assert!(r[2].parse::<f64>().unwrap() > 1.0, "server RSS {r:?}");
        assert_eq!(r[7], "0", "errors in {r:?}");
        assert_eq!(r[8], "0", "errors in {r:?}");
    }
    // Once the ramp is over, all four are open and their pushes are answered.
    let mid = &rows[1];
    assert_eq!(mid[3], "4", "{mid:?}\n{text}");
    assert!(mid[4].parse::<u64>().unwrap() >= 4, "{mid:?}");
    assert!(mid[6].parse::<f64>().unwrap() > 0.0, "{mid:?}");
    assert!(text.contains("errors: 0"), "{text}");
    let answered: u64 = text
        .lines()
        .find_map(|l| l.split("answered: ").nth(1))
        .map(|r| r.split(';').next().unwrap().trim().parse().unwrap())
        .unwrap();
    assert!(answered >= 16, "{text}");

    // Without the token the server refuses, and loadgen says so and fails.
    let url = format!("https://localhost:{}", s.addr.port());
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_recoil"))
        .args([
            "loadgen",
            "--soak",
            "--addr",
            &url,
            "--duration",
            "1",
            "--sessions",
            "1",
            "--ca",
        ])
        .arg(path("ca.pem"))
        .env_remove("RECOIL_TOKEN")
        .output()
        .unwrap();
    assert!(!o.status.success());
    let all = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(all.contains("missing bearer token"), "{all}");
}

/// `--reconnect`: the server goes away under load (shutdown: every session ends UNAVAILABLE) and
/// a new one starts on the same address; every session re-opens on it, re-sends its last second
/// of poses and is answered again, and nothing is reported as an error.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn loadgen_reopens_its_sessions_when_the_server_comes_back() {
    let mut config = Config::default();
    config.server.shutdown_grace = 0.5;
    let first = TestServer::start(small_index().await.unwrap(), config.clone())
        .await
        .unwrap();
    let (addr, url) = (first.addr, first.url());
    let run = tokio::task::spawn_blocking(move || {
        std::process::Command::new(env!("CARGO_BIN_EXE_recoil"))
            .args([
                "loadgen",
                "--addr",
                &url,
                "--sessions",
                "4",
                "--duration",
                "6",
            ])
            .args(["--ramp", "0.2", "--perturb-every", "0.5", "--reconnect"])
            .output()
            .unwrap()
    });
    tokio::time::sleep(std::time::Duration::from_millis(1500)).await;
    first.shutdown().await.unwrap();
    let _second = TestServer::start_at(small_index().await.unwrap(), config, addr)
        .await
        .unwrap();
    let out = run.await.unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("errors: 0"), "{text}");
    let reopened: u64 = text
        .lines()
        .find_map(|l| l.strip_prefix("re-opened: "))
        .and_then(|r| r.split_whitespace().next()?.parse().ok())
        .expect("a re-opened line");
    assert!(reopened >= 4, "{text}");
    assert!(text.contains("Unavailable: server shutting down"), "{text}");
    // Pushes were answered after the restart too: more than the first 1.5 s could hold.
    let answered: u64 = text
        .lines()
        .find_map(|l| l.split("answered: ").nth(1))
        .and_then(|r| r.split(';').next()?.trim().parse().ok())
        .unwrap();
    assert!(answered > 4 * 3, "{text}");
}
