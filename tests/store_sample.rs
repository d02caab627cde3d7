//! The sample database from the shared captures (all of `mocap::data_dir()`, with
//! config/mocap-sample.toml and the analysis detector), plus a real simulated labelled set;
//! built twice to show it tops up idempotently.

use std::path::PathBuf;
use std::sync::Arc;

use recoil::store::{self, ingest::NoProgress, sample::SampleOptions};

fn data() -> PathBuf {
    let d = recoil::mocap::data_dir().expect("shared mocap folder (set RECOIL_MOCAP_DIR)");
    std::fs::canonicalize(d).unwrap()
}

#[tokio::test]
async fn the_sample_database_holds_every_shared_capture_and_a_simulated_labelled_set() {
    let (d, tmp) = (data(), tempfile::tempdir().unwrap());
    // A real simulated set: six pushes of `recoil simulate-pushes --preset sample`, spread over
    // the plan (BVH windows + one manifest).
    let out = tmp.path().join("sim");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_recoil"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["simulate-pushes", "--input"])
        .arg(&d)
        .arg("--out")
        .arg(&out)
        .args([
            "--preset",
            "sample",
            "--seed",
            "5",
            "--limit",
            "6",
            "--physical",
        ])
        .status()
        .unwrap();
    assert!(status.success());
    let sim = out.join("manifest.toml");
    let opts = SampleOptions {
        mocap_dir: d.clone(),
        db_path: tmp.path().join("sample.db"),
        sim_manifest: Some(sim),
        work_dir: None,
        batch_size: 16,
    };
    let s = store::sample::build(&opts, Arc::new(NoProgress))
        .await
        .unwrap();
    let all = store::sample::sample_manifest(&d).unwrap();
    let m = store::sample::ingestable(all.clone());
    assert!(s.real.ok(), "{:?}", s.real.failed);
    assert_eq!(
        s.real.ingested,
        m.clips.len(),
        "every capture the manifest lists that is present and not held out"
    );
    // The held-out families stay out: their skeletons are ones the database does not hold.
    let held_out = all.clips.iter().filter(|c| c.held_out).count();
    assert!(held_out >= 14, "{held_out} held-out entries");
    assert!(m.clips.iter().all(|c| !c.held_out));
    let sim = s.simulated.as_ref().unwrap();
    assert_eq!((sim.ingested, sim.events), (6, 6), "{sim:?}");
    assert_eq!(s.db.skeletons.len(), 3, "CMU Daz, CMU ASF, LAFAN1");
    assert_eq!(s.db.clips as usize, m.clips.len() + 6);
    let detected: i64 = s.db.subsets.iter().map(|x| x.events - x.labelled).sum();
    assert!(
        detected > 0,
        "the analysis detector finds pushes in the LAFAN1 push takes"
    );
    // Detected pushes come only from the takes recorded with pushes (the manifest's
    // `pushes = "detect"`), and only the confident ones: a clean jump's landing or a run's
    // cut is no push, and a weak find on a pushed take is as likely the take's own gait.
    {
        let pool = store::open(&opts.db_path).await.unwrap();
        let found: Vec<(String, f64)> = sqlx::query_as(
            "SELECT c.source_path, e.score FROM events e JOIN clips c ON c.id = e.clip_id
             WHERE e.labelled = 0",
        )
        .fetch_all(&pool)
        .await
        .unwrap();
        pool.close().await;
        assert_eq!(found.len() as i64, detected);
        let searched: Vec<String> = m
            .clips
            .iter()
            .filter(|c| c.pushes == Some(recoil::mocap::manifest::PushSearch::Detect))
            .map(|c| c.path.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert!(
            (10..m.clips.len() / 2).contains(&searched.len()),
            "{searched:?}"
        );
        let least = m
            .defaults
            .min_push_score
            .expect("the sample's confidence floor");
        for (path, score) in &found {
            assert!(
                searched.iter().any(|f| path.ends_with(f.as_str())),
                "a push detected in {path}, a capture without pushes"
            );
            assert!(
                *score >= least as f64,
                "{path}: a push of confidence {score} kept"
            );
        }
    }

    // Again: nothing new.
    let again = store::sample::build(&opts, Arc::new(NoProgress))
        .await
        .unwrap();
    assert_eq!(
        (again.real.ingested, again.real.unchanged),
        (0, m.clips.len())
    );
    assert_eq!(again.db, s.db);

    let pool = store::open(&opts.db_path).await.unwrap();
    let (index, stats) = store::load_index_with_stats(&pool).await.unwrap();
    assert_eq!(index.clips.len(), m.clips.len() + 6);
    assert_eq!(stats.events as i64, s.db.events);
    let labelled: Vec<usize> = (0..index.events.len())
        .filter(|&e| index.events[e].labelled)
        .collect();
    assert_eq!(labelled.len(), 6);
    assert!(index.events.iter().all(|e| !e.momenta.is_empty()));
    // Every simulated window finds the capture it was made from, at the push: its group names
    // the base clip, and the base's frames before the push are the window's.
    for &e in &labelled {
        let ev = &index.events[e];
        assert!(
            ev.outcome.is_some(),
            "{}: the manifest's outcome is lost",
            ev.group
        );
        let (base, _) = ev.group.rsplit_once('@').unwrap();
        let (tc, tf) = index.twins[e].unwrap_or_else(|| panic!("no twin for {}", ev.group));
        assert_eq!(index.clips[tc].name, base);
        let (w, b) = (&index.clips[ev.clip].clip, &index.clips[tc].clip);
        assert!((w.root_translation[ev.frame] - b.root_translation[tf]).length() < 0.01);
    }
}
