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
