//! `recoil inspect` as a user runs it: text and JSON, manifest options, a bad file among good.

#[path = "foundation_common.rs"]
mod common;

use std::process::Command;

fn recoil() -> Command {
    Command::new(env!("CARGO_BIN_EXE_recoil"))
}

#[test]
fn a_bad_file_is_named_with_its_line_and_the_others_still_print() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.bvh");
    std::fs::write(
        &bad,
        "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n1 2 3\n1 x 3\n",
    )
    .unwrap();
    let good = common::mocap().join("cmu/run/09_01.bvh");
    let out = recoil()
        .arg("inspect")
        .arg(&bad)
        .arg(&good)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.bvh") && err.contains("line 11"), "{err}");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("09_01.bvh") && text.contains("43 joints"),
        "{text}"
    );
}

#[test]
fn json_with_the_manifest_applies_its_load_options() {
    let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/config/mocap-sample.toml");
    let file = common::mocap().join("cmu/jump/16_01.bvh");
    let out = recoil()
        .args(["inspect", "--json", "--manifest", manifest])
        .arg(&file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let r = &v[0];
    assert_eq!(r["joints"], 31);
    assert_eq!(r["fps"].as_f64().unwrap().round(), 120.0);
    assert_eq!(r["motion"], "jump");
    assert_eq!(r["labelled_motion"], "jump");
    assert!((r["scale"].as_f64().unwrap() - 0.056444).abs() < 1e-5);
    assert!(r["perturbations"].as_array().unwrap().is_empty());
    // Flags win over the manifest.
    let out = recoil()
        .args(["inspect", "--json", "--manifest", manifest, "--fps", "30"])
        .arg(&file)
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v[0]["fps"].as_f64().unwrap().round(), 30.0);
}
