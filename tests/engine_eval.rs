//! `recoil eval` end to end on a small real SQLite database: the CMU walks of ../shared/mocap
//! ingested with a manifest that labels one subset's worth of events (walk / back / b / front)
//! at many frames, so the subset holds enough candidates for eq. 8 to choose among. Checks the
//! Markdown table's structure and that retrieval by eq. 8 beats a random pick from the subset.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;

use recoil::engine::eval::Method;
use recoil::mocap::{LoadOptions, Scale, bvh};

fn recoil(args: &[&str], dir: &Path) -> std::process::Output {
    let out = Command::new(env!("CARGO_BIN_EXE_recoil"))
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "recoil {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// A manifest labelling a push every 0.25 s (from 0.5 s to 1.6 s before the end) of each walk.
fn manifest(mocap: &Path) -> (String, usize) {
    let mut m = String::from("[defaults]\nsubject_mass = 70.0\nsubject_height = 1.78\n");
    let mut events = 0;
    let mut walks: Vec<_> = std::fs::read_dir(mocap.join("cmu/walk"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "bvh"))
        .collect();
    walks.sort();
    for path in walks {
        let mut clip = bvh::read_file(&path).unwrap();
        clip.apply(&LoadOptions {
            scale: Scale::Fixed(0.01),
            fps: None,
            skip_frames: 1,
            ..Default::default()
        });
        let dt = clip.frame_time;
        let rel = path.strip_prefix(mocap).unwrap().display().to_string();
        let _ = write!(
            m,
            "\n[[clip]]\npath = \"{rel}\"\nmotion = \"walk\"\nskip_frames = 1\nscale = 0.01\n"
        );
        let mut t = 0.5;
        while t + 1.6 < clip.duration() {
            let frame = (t / dt).round() as usize;
            let _ = write!(
                m,
                "\n[[clip.perturbation]]\nframe = {frame}\nexertion = \"back\"\nstrength = \"b\"\ndirection = \"front\"\nforce = [0.0, 0.0, -200.0]\nduration = 0.1\nimpulse = 20.0\n"
            );
            events += 1;
            t += 0.25;
        }
    }
    (m, events)
}

#[test]
fn eval_on_a_small_database_writes_the_table_and_eq8_beats_random() {
    let mocap = recoil::mocap::data_dir().expect("shared mocap (set RECOIL_MOCAP_DIR)");
    let dir = tempfile::tempdir().unwrap();
    let (text, labelled) = manifest(&mocap);
    assert!(labelled >= 20, "only {labelled} events labelled");
    let m = dir.path().join("walks.toml");
    std::fs::write(&m, text).unwrap();
    let db = dir.path().join("small.db");
    let mocap_s = mocap.display().to_string();
    let (m_s, db_s) = (m.display().to_string(), db.display().to_string());
    recoil(
        &[
            "ingest",
            "--manifest",
            &m_s,
            "--root",
            &mocap_s,
            "--db",
            &db_s,
        ],
        dir.path(),
    );

    // Notes below the marker survive a rewrite.
    let out = dir.path().join("docs/evaluation.md");
    std::fs::create_dir_all(out.parent().unwrap()).unwrap();
    std::fs::write(
        &out,
        "stale table\n<!-- notes: kept by recoil eval -->\nour notes\n",
    )
    .unwrap();
    let json = dir.path().join("eval.json");
    let (out_s, json_s) = (out.display().to_string(), json.display().to_string());
    recoil(
        &[
            "eval",
            "--db",
            &db_s,
            "--out",
            &out_s,
            "--json",
            &json_s,
            "--dataset",
            "CMU walks, one labelled subset",
        ],
        dir.path(),
    );

    let md = std::fs::read_to_string(&out).unwrap();
    assert!(md.starts_with("# recoil evaluation"), "{md}");
    assert!(md.contains("CMU walks, one labelled subset"));
    assert!(
        !md.contains("stale table") && md.ends_with("our notes\n"),
        "{md}"
    );
    // The method table is the first run of table lines; the per-kind table follows.
    let table: Vec<&str> = md
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .collect();
    let kinds: Vec<&str> = md
        .lines()
        .skip_while(|l| !l.starts_with("| kind"))
        .take_while(|l| l.starts_with('|'))
        .collect();
    // One kind (CMU walks), ours against ours pooled.
    assert_eq!(kinds.len(), 3, "{md}");
    assert!(kinds[2].contains(" / "), "{}", kinds[2]);
    let columns = table[0].matches('|').count();
    assert!(table[0].starts_with("| method | queries | MPJPE cm (mean)"));
    assert!(table[1].starts_with("|---|"));
    assert_eq!(table.len(), 2 + Method::ALL.len());
    for (row, m) in table[2..].iter().zip(Method::ALL) {
        assert!(row.starts_with(&format!("| {} |", m.name())), "{row}");
        assert_eq!(row.matches('|').count(), columns, "{row}");
    }

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let queries = report["queries"].as_u64().unwrap() as usize;
    assert!(
        queries * 10 >= labelled * 8,
        "{queries} of {labelled} queries ran"
    );
    let mut sums: HashMap<String, (f64, usize)> = HashMap::new();
    for o in report["outcomes"].as_array().unwrap() {
        let heading = o["heading_deg"].as_f64().unwrap();
        assert!((0.0..=180.0).contains(&heading), "heading {heading}°");
        let e = sums
            .entry(o["method"].as_str().unwrap().to_string())
            .or_default();
        e.0 += o["mpjpe_cm"].as_f64().unwrap();
        e.1 += 1;
    }
    let mean = |m: &str| {
        let (s, n) = sums[m];
        assert_eq!(n, queries, "{m}");
        s / n as f64
    };
    let (paper, random) = (mean("Paper"), mean("RandomInSubset"));
    assert!(
        paper < random,
        "eq. 8 ({paper:.2} cm) should beat a random pick ({random:.2} cm)"
    );
    assert!(mean("Ours") < random, "ours {:.2} cm", mean("Ours"));
}
