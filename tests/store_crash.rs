//! Crash safety: the real `recoil ingest` binary is killed (SIGKILL) in the middle of a batch's
//! transaction; the database must open, pass `PRAGMA integrity_check`, and hold exactly the
//! batches committed before. Data: the 10 CMU run captures, 2 files per batch.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

fn data() -> PathBuf {
    let d = recoil::mocap::data_dir().expect("shared mocap folder (set RECOIL_MOCAP_DIR)");
    std::fs::canonicalize(d).unwrap()
}

fn ingest_cmd(dir: &Path, db: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_recoil"));
    c.args([
        "ingest",
        dir.to_str().unwrap(),
        "--batch",
        "2",
        "--db",
        db.to_str().unwrap(),
    ]);
    c
}

#[tokio::test]
async fn killed_mid_batch_the_database_holds_exactly_the_committed_batches() {
    let (runs, tmp) = (data().join("cmu/run"), tempfile::tempdir().unwrap());
    let db = tmp.path().join("crash.db");
    // Batch 3 stops after writing its first clip, inside its transaction (a test hook).
    let mut child = ingest_cmd(&runs, &db)
        .env("RECOIL_INGEST_STALL_BATCH", "3")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if line.contains("stalling inside a batch") {
                let _ = tx.send(());
            }
        }
    });
    // Bounded wait: the hook line comes after two committed batches (well under a second).
    let stalled = rx.recv_timeout(Duration::from_secs(120));
    child.kill().unwrap(); // SIGKILL: no destructor, no rollback, no checkpoint
    child.wait().unwrap();
    stalled.expect("the ingest reached batch 3");
    assert!(db.exists());

    let pool = recoil::store::open(&db).await.unwrap();
    let ok: String = sqlx::query_scalar("PRAGMA integrity_check")
        .fetch_one(&pool)
        .await
        .unwrap();
    assert_eq!(ok, "ok");
    let fk: Vec<(String, i64, String, i64)> = sqlx::query_as("PRAGMA foreign_key_check")
        .fetch_all(&pool)
        .await
        .unwrap();
    assert!(fk.is_empty(), "{fk:?}");
    let names: Vec<String> = sqlx::query_scalar("SELECT name FROM clips ORDER BY name")
        .fetch_all(&pool)
        .await
        .unwrap();
    // Files are taken in sorted order: batches 1 and 2 are the first four.
    assert_eq!(
        names,
        ["02_03", "09_01", "09_02", "09_03"],
        "exactly batches 1 and 2"
    );
    for t in ["frames", "clip_momenta"] {
        let n: i64 = sqlx::query_scalar(sqlx::AssertSqlSafe(format!("SELECT COUNT(*) FROM {t}")))
            .fetch_one(&pool)
            .await
            .unwrap();
        assert_eq!(n, 4, "{t}: one row per committed clip");
    }
    let index = recoil::store::load_index(&pool).await.unwrap();
    assert_eq!(index.clips.len(), 4);
    pool.close().await;

    // Running again finishes the job without repeating the committed clips.
    let out = ingest_cmd(&runs, &db).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary = String::from_utf8_lossy(&out.stdout);
    assert!(
        summary.contains("6 ingested") && summary.contains("4 unchanged"),
        "{summary}"
    );
}

/// Without the hook: SIGKILL as soon as batch 2 reports its commit, wherever the process is
/// then (usually parsing or writing batch 3). The database must hold a whole number of batches,
/// at least the two reported: a prefix of the sorted file list, each clip complete.
#[tokio::test]
async fn killed_at_an_arbitrary_moment_the_database_holds_whole_batches() {
    let (mocap, tmp) = (data(), tempfile::tempdir().unwrap());
    let dir = mocap.join("cmu");
    let db = tmp.path().join("crash.db");
    let mut child = ingest_cmd(&dir, &db)
        .env("RUST_LOG", "recoil=info")
        .env("NO_COLOR", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if line.contains("batch committed") && line.contains("batch=2") {
                let _ = tx.send(());
            }
        }
    });
    let seen = rx.recv_timeout(Duration::from_secs(120));
    child.kill().unwrap();
    child.wait().unwrap();
    seen.expect("batch 2 committed");

    let pool = recoil::store::open(&db).await.unwrap();
    let ok: String = sqlx::query_scalar("PRAGMA integrity_check")
        .fetch_one(&pool)
        .await
        .unwrap();
    assert_eq!(ok, "ok");
    let stored: Vec<String> =
        sqlx::query_scalar("SELECT source_path FROM clips ORDER BY source_path")
            .fetch_all(&pool)
            .await
            .unwrap();
    let files = recoil::store::ingest::collect_files(&[dir]).unwrap();
    let n = stored.len();
    eprintln!("{n} of {} clips committed when killed", files.len());
    assert!(
        n >= 4 && (n.is_multiple_of(2) || n == files.len()),
        "{n} clips: not whole batches of 2"
    );
    let prefix: Vec<String> = files[..n].iter().map(|p| p.display().to_string()).collect();
    assert_eq!(stored, prefix, "the first {n} files, in batch order");
    let complete: i64 = sqlx::query_scalar(
        "SELECT COUNT(*) FROM clips c JOIN frames f ON f.clip_id = c.id
         JOIN clip_momenta m ON m.clip_id = c.id",
    )
    .fetch_one(&pool)
    .await
    .unwrap();
    assert_eq!(
        complete as usize, n,
        "every stored clip has its frames and momenta"
    );
}
