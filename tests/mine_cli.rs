//! `recoil mine-pushes` on LAFAN1's pushed takes through the real binary: it finds pushes with
//! a confidence, keeps the confident ones, and its manifest ingests them as labelled events.

use std::process::Command;

fn recoil(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_recoil"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn mined_pushes_ingest_as_labelled_events() {
    let d = std::fs::canonicalize(recoil::mocap::data_dir().expect("shared mocap")).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    // Two pushed takes of the sample manifest: a push-and-stumble run and an obstacle stumble.
    let manifest = tmp.path().join("takes.toml");
    std::fs::write(
        &manifest,
        "[[clip]]\npath = \"lafan1/segments/pushAndStumble1_subject2_run.bvh\"\nscale = 0.01\n\n\
         [[clip]]\npath = \"lafan1/segments/obstacles5_subject3_stumble.bvh\"\nscale = 0.01\n\n\
         [[clip]]\npath = \"lafan1/segments/walk1_subject1_walk2.bvh\"\nscale = 0.01\n",
    )
    .unwrap();
    let out = tmp.path().join("mined.toml");
    let (ok, stdout, stderr) = recoil(&[
        "mine-pushes",
        "--input",
        d.to_str().unwrap(),
        "--manifest",
        manifest.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}{stdout}");
    // The clean walk has no pushed-take name, so it is not mined.
    assert!(!stdout.contains("walk1_subject1_walk2"), "{stdout}");
    let mined = recoil::mocap::manifest::Manifest::load(&out).unwrap();
    let kept: usize = mined.clips.iter().map(|c| c.perturbations.len()).sum();
    assert!(kept >= 1, "nothing kept:\n{stdout}");
    assert!(stdout.contains(&format!("{kept} of ")), "{stdout}");
    for c in &mined.clips {
        assert!(c.motion.is_some(), "{:?} has no motion type", c.path);
        for p in &c.perturbations {
            assert!(p.impulse > 0.0 && p.duration > 0.0, "{p:?}");
        }
    }
    // Ingested from its manifest, every kept push is a labelled event.
    let db = tmp.path().join("m.db");
    let paths: Vec<String> = mined
        .clips
        .iter()
        .map(|c| d.join(&c.path).to_string_lossy().into_owned())
        .collect();
    let mut args = vec!["ingest"];
    args.extend(paths.iter().map(String::as_str));
    args.extend([
        "--manifest",
        out.to_str().unwrap(),
        "--root",
        d.to_str().unwrap(),
        "--db",
        db.to_str().unwrap(),
    ]);
    let (ok, stdout, stderr) = recoil(&args);
    assert!(ok, "{stderr}{stdout}");
    let (ok, stats, stderr) = recoil(&["db", "stats", "--db", db.to_str().unwrap(), "--json"]);
    assert!(ok, "{stderr}");
    let s: serde_json::Value = serde_json::from_str(&stats).unwrap();
    let labelled: i64 = s["subsets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["labelled"].as_i64().unwrap())
        .sum();
    assert_eq!(labelled, kept as i64, "{s}");
}
