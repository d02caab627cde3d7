//! The sample database from the shared captures (all of `mocap::data_dir()`, with
//! config/mocap-sample.toml and the analysis detector), plus a labelled set through the
//! simulated-set hook; built twice to show it tops up idempotently.

use std::path::PathBuf;
use std::sync::Arc;

use recoil::store::{self, ingest::NoProgress, sample::SampleOptions};

fn data() -> PathBuf {
    let d = recoil::mocap::data_dir().expect("shared mocap folder (set RECOIL_MOCAP_DIR)");
    std::fs::canonicalize(d).unwrap()
}

#[tokio::test]
async fn the_sample_database_holds_every_shared_capture_and_the_hooked_labelled_set() {
    let (d, tmp) = (data(), tempfile::tempdir().unwrap());
    // Stand-in for `simulate-pushes --preset sample` output (BVH windows + one manifest): a
    // window of a real walk, written as BVH, with one labelled push.
    let mut base = recoil::mocap::bvh::read_file(d.join("cmu/walk/07_01.bvh")).unwrap();
    base.apply(&recoil::mocap::LoadOptions {
        scale: recoil::mocap::Scale::Fixed(0.01),
        fps: None,
        skip_frames: 1,
    });
    let window = tmp.path().join("07_01_w0.bvh");
    std::fs::write(
        &window,
        recoil::mocap::bvh::to_string(&base.slice(20, 200), 0.01),
    )
    .unwrap();
    let sim = tmp.path().join("sim.toml");
    std::fs::write(
        &sim,
        "[[clip]]\npath = \"07_01_w0.bvh\"\nmotion = \"walk\"\nscale = 0.01\n\
         source = \"cmu/walk/07_01.bvh\"\n[[clip.perturbation]]\nframe = 50\n\
         exertion = \"right_shoulder\"\nstrength = \"b\"\ndirection = \"left\"\n\
         force = [-200.0, 0.0, 0.0]\nduration = 0.1\nimpulse = 20.0\n",
    )
    .unwrap();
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
    let m = store::sample::sample_manifest(&d).unwrap();
    assert!(s.real.ok(), "{:?}", s.real.failed);
    assert_eq!(
        s.real.ingested,
        m.clips.len(),
        "every capture the manifest lists"
    );
    let sim = s.simulated.as_ref().unwrap();
    assert_eq!((sim.ingested, sim.events), (1, 1), "{sim:?}");
    assert_eq!(s.db.skeletons.len(), 3, "CMU Daz, CMU ASF, LAFAN1");
    assert_eq!(s.db.clips as usize, m.clips.len() + 1);
    let detected: i64 = s.db.subsets.iter().map(|x| x.events - x.labelled).sum();
    assert!(
        detected > 0,
        "the analysis detector finds pushes in the LAFAN1 push takes"
    );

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
    assert_eq!(index.clips.len(), m.clips.len() + 1);
    assert_eq!(stats.events as i64, s.db.events);
    let labelled: Vec<_> = index.events.iter().filter(|e| e.labelled).collect();
    assert_eq!(labelled.len(), 1);
    assert_eq!(labelled[0].group, format!("07_01@{:.3}", 50.0 / 120.0));
    assert!(index.events.iter().all(|e| !e.momenta.is_empty()));
}
