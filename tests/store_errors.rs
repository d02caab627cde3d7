//! Bad input through the real `recoil ingest` binary: a malformed file among good ones, and
//! manifests naming a missing file, an unknown label or a joint the skeleton lacks.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn data() -> PathBuf {
    let d = recoil::mocap::data_dir().expect("shared mocap folder (set RECOIL_MOCAP_DIR)");
    std::fs::canonicalize(d).unwrap()
}

fn recoil(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_recoil"))
        .args(args)
        .output()
        .expect("run recoil")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

async fn clip_names(db: &Path) -> Vec<String> {
    let pool = recoil::store::open(db).await.unwrap();
    sqlx::query_scalar("SELECT name FROM clips ORDER BY name")
        .fetch_all(&pool)
        .await
        .unwrap()
}

/// A small valid BVH whose skeleton has no arms (so no shoulder joint).
const ARMLESS: &str = "HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {
      OFFSET 0 10 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.033333
0 90 0 0 0 0 0 0 0
0 90 1 0 1 0 0 2 0
0 90 2 0 2 0 0 4 0
";

#[tokio::test]
async fn a_malformed_file_is_reported_and_the_rest_goes_in() {
    let (d, tmp) = (data(), tempfile::tempdir().unwrap());
    let bad = tmp.path().join("broken.bvh");
    // Line 20 (the second frame) carries a value that is not a number.
    std::fs::write(
        &bad,
        ARMLESS.replace("0 90 1 0 1 0 0 2 0", "0 90 1 0 x 0 0 2 0"),
    )
    .unwrap();
    let db = tmp.path().join("t.db");
    let good1 = d.join("cmu/run/09_01.bvh");
    let good2 = d.join("cmu/run/09_02.bvh");
    let out = recoil(&[
        "ingest",
        good1.to_str().unwrap(),
        bad.to_str().unwrap(),
        good2.to_str().unwrap(),
        "--db",
        db.to_str().unwrap(),
    ]);
    let err = text(&out.stderr);
    assert!(!out.status.success(), "exit code must say a file failed");
    assert!(
        err.contains(&bad.display().to_string()),
        "path reported: {err}"
    );
    assert!(err.contains("line 20"), "line reported: {err}");
    assert!(
        text(&out.stdout).contains("2 ingested"),
        "{}",
        text(&out.stdout)
    );
    assert_eq!(clip_names(&db).await, vec!["09_01", "09_02"]);
}

#[tokio::test]
async fn a_manifest_naming_a_missing_file_stops_before_writing() {
    let tmp = tempfile::tempdir().unwrap();
    let m = tmp.path().join("m.toml");
    std::fs::write(
        &m,
        "[[clip]]\npath = \"nowhere/gone.bvh\"\nmotion = \"walk\"\n",
    )
    .unwrap();
    let db = tmp.path().join("t.db");
    let out = recoil(&[
        "ingest",
        "--manifest",
        m.to_str().unwrap(),
        "--db",
        db.to_str().unwrap(),
    ]);
    let err = text(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("do not exist") && err.contains("nowhere/gone.bvh"),
        "{err}"
    );
}

#[test]
fn a_manifest_with_an_unknown_label_is_rejected_with_its_line() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("a.bvh"), ARMLESS).unwrap();
    let m = tmp.path().join("m.toml");
    std::fs::write(
        &m,
        "[[clip]]\npath = \"a.bvh\"\n[[clip.perturbation]]\nframe = 1\nexertion = \"elbow\"\n\
         strength = \"a\"\ndirection = \"front\"\nforce = [0.0, 0.0, -90.0]\nduration = 0.1\nimpulse = 9.0\n",
    )
    .unwrap();
    let db = tmp.path().join("t.db");
    let out = recoil(&[
        "ingest",
        "--manifest",
        m.to_str().unwrap(),
        "--db",
        db.to_str().unwrap(),
    ]);
    let err = text(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("m.toml") && err.contains("elbow") && err.contains("line 5"),
        "{err}"
    );
    assert!(
        !db.exists(),
        "nothing written for a manifest that does not parse"
    );
}

#[tokio::test]
async fn a_label_naming_a_joint_the_skeleton_lacks_is_a_clear_error() {
    let (d, tmp) = (data(), tempfile::tempdir().unwrap());
    std::fs::write(tmp.path().join("armless.bvh"), ARMLESS).unwrap();
    let good = d.join("cmu/run/09_01.bvh");
    let m = tmp.path().join("m.toml");
    std::fs::write(
        &m,
        format!(
            "[[clip]]\npath = \"armless.bvh\"\nmotion = \"walk\"\nscale = 0.01\n[[clip.perturbation]]\nframe = 1\n\
             exertion = \"left_shoulder\"\nstrength = \"a\"\ndirection = \"front\"\n\
             force = [0.0, 0.0, -90.0]\nduration = 0.1\nimpulse = 9.0\n\
             [[clip]]\npath = \"{}\"\nmotion = \"run\"\n",
            good.display()
        ),
    )
    .unwrap();
    let db = tmp.path().join("t.db");
    let out = recoil(&[
        "ingest",
        "--manifest",
        m.to_str().unwrap(),
        "--db",
        db.to_str().unwrap(),
    ]);
    let err = text(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("armless.bvh")
            && err.contains("left_shoulder")
            && err.contains("names no joint"),
        "{err}"
    );
    assert_eq!(
        clip_names(&db).await,
        vec!["09_01"],
        "the other clip still goes in"
    );
}
