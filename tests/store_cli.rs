//! `recoil ingest --json` and `recoil db stats --json` through the real binary.

use std::process::Command;

fn recoil(args: &[&str]) -> (bool, serde_json::Value, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_recoil"))
        .args(args)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let v = serde_json::from_str(&stdout).unwrap_or(serde_json::Value::Null);
    (
        out.status.success(),
        v,
        String::from_utf8_lossy(&out.stderr).into_owned() + &stdout,
    )
}

#[test]
fn ingest_then_stats_as_json() {
    let d = std::fs::canonicalize(recoil::mocap::data_dir().expect("shared mocap")).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let db = tmp.path().join("t.db");
    let db = db.to_str().unwrap();
    let jump = d.join("cmu/jump/16_01.bvh");
    let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/config/mocap-sample.toml");
    let (ok, r, log) = recoil(&[
        "ingest",
        jump.to_str().unwrap(),
        d.join("cmu/run/09_05.bvh").to_str().unwrap(),
        "--manifest",
        manifest,
        "--root",
        d.to_str().unwrap(),
        "--db",
        db,
        "--json",
    ]);
    assert!(ok, "{log}");
    assert_eq!(r["ingested"], 2, "{log}");
    let (ok, s, log) = recoil(&["db", "stats", "--db", db, "--json"]);
    assert!(ok, "{log}");
    assert_eq!(s["clips"], 2);
    assert_eq!(s["schema_version"], 4);
    let motions: Vec<&str> = s["motion_types"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["motion"].as_str().unwrap())
        .collect();
    assert_eq!(motions, ["jump", "run"]);
    // 16_01 at its true 120 Hz (the manifest's fps), 322 frames, none skipped.
    let frames = s["frames"].as_i64().unwrap();
    assert_eq!(frames, 322 + 143, "{s}");
    let (ok, _, log) = recoil(&[
        "db",
        "stats",
        "--db",
        tmp.path().join("none.db").to_str().unwrap(),
    ]);
    assert!(!ok && log.contains("does not exist"), "{log}");
}
