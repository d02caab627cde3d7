//! `recoil fetch-sample` against a local HTTP server on 127.0.0.1 serving the shared captures
//! (`--base-url`): every file arrives and is verified; a transfer cut short resumes with a
//! Range request; a corrupted file is refused and deleted; a second run fetches nothing.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::{Arc, Mutex};

use axum::Router;
use axum::body::{Body, Bytes};
use axum::extract::{Path as UrlPath, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;

/// What the mirror does besides serving files.
#[derive(Default)]
struct Mirror {
    root: PathBuf,
    /// Files served with one byte changed.
    corrupt: HashSet<String>,
    /// Files whose next full response stops halfway (the connection drops).
    cut: Mutex<HashSet<String>>,
    /// Range requests seen, by file.
    ranges: Mutex<Vec<String>>,
}

async fn file(
    State(m): State<Arc<Mirror>>,
    UrlPath(path): UrlPath<String>,
    headers: HeaderMap,
) -> Response {
    let Ok(mut bytes) = std::fs::read(m.root.join(&path)) else {
        return StatusCode::NOT_FOUND.into_response();
    };
    if m.corrupt.contains(&path) {
        bytes[1000] ^= 0x20;
    }
    let from = headers
        .get(header::RANGE)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("bytes="))
        .and_then(|v| v.trim_end_matches('-').parse::<usize>().ok());
    if let Some(from) = from {
        m.ranges.lock().unwrap().push(path.clone());
        let len = bytes.len();
        let range = format!("bytes {from}-{}/{len}", len - 1);
        return (
            StatusCode::PARTIAL_CONTENT,
            [(header::CONTENT_RANGE, range)],
            bytes[from..].to_vec(),
        )
            .into_response();
    }
    if m.cut.lock().unwrap().remove(&path) {
        // Announce the whole length, send half, then fail the body: the client sees a
        // connection that ends early.
        // (The failure waits a moment so the first half is on the wire before the cut.)
        use futures::StreamExt;
        let half = Bytes::from(bytes[..bytes.len() / 2].to_vec());
        let first = futures::stream::iter([Ok::<_, std::io::Error>(half)]);
        let cut = futures::stream::once(async {
            tokio::time::sleep(std::time::Duration::from_millis(200)).await;
            Err(std::io::Error::other("cut"))
        });
        return (
            [(header::CONTENT_LENGTH, bytes.len().to_string())],
            Body::from_stream(first.chain(cut)),
        )
            .into_response();
    }
    bytes.into_response()
}

async fn mirror(m: Arc<Mirror>) -> String {
    let app = Router::new().route("/cmu/{*path}", get(file)).with_state(m);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(async move { axum::serve(listener, app).await });
    format!("http://{addr}/cmu")
}

async fn fetch(to: &Path, base: &str) -> Output {
    let (to, base) = (to.to_path_buf(), base.to_string());
    tokio::task::spawn_blocking(move || {
        Command::new(env!("CARGO_BIN_EXE_recoil"))
            .args(["fetch-sample", "--to"])
            .arg(&to)
            .args(["--base-url", &base])
            .output()
            .unwrap()
    })
    .await
    .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fetches_verifies_resumes_and_refuses_a_corrupted_file() {
    let shared = recoil::mocap::data_dir().expect("shared mocap (set RECOIL_MOCAP_DIR)");
    let dir = tempfile::tempdir().unwrap();
    let m = Arc::new(Mirror {
        root: shared.join("cmu"),
        corrupt: ["run/09_03.bvh".to_string()].into(),
        cut: Mutex::new(["walk/07_01.bvh".to_string()].into()),
        ..Default::default()
    });
    let base = mirror(m.clone()).await;

    // First run: one transfer is cut, one file is corrupted.
    let first = fetch(dir.path(), &base).await;
    let log = stderr(&first);
    assert!(!first.status.success(), "{log}");
    assert!(log.contains("run/09_03.bvh: md5"), "{log}");
    assert!(log.contains("refused"), "{log}");
    let got = dir.path().join("cmu");
    assert!(
        !got.join("run/09_03.bvh").exists(),
        "a corrupted file is kept"
    );
    assert!(
        !got.join("run/09_03.bvh.part").exists(),
        "a corrupted part is kept"
    );
    assert!(
        got.join("walk/07_01.bvh.part").exists(),
        "the cut transfer's part is gone: {log}"
    );
    assert!(!got.join("walk/07_01.bvh").exists());
    assert_eq!(
        std::fs::read(got.join("walk/02_01.bvh")).unwrap(),
        std::fs::read(shared.join("cmu/walk/02_01.bvh")).unwrap()
    );

    // Second run with a healthy mirror: the cut file resumes by a Range request.
    let healthy = Arc::new(Mirror {
        root: shared.join("cmu"),
        ..Default::default()
    });
    let base = mirror(healthy.clone()).await;
    let second = fetch(dir.path(), &base).await;
    let log = stderr(&second);
    assert!(second.status.success(), "{log}");
    assert!(log.contains("30/30 files verified"), "{log}");
    assert!(log.contains("(2 fetched now)"), "{log}");
    assert_eq!(*healthy.ranges.lock().unwrap(), vec!["walk/07_01.bvh"]);
    assert_eq!(
        std::fs::read(got.join("walk/07_01.bvh")).unwrap(),
        std::fs::read(shared.join("cmu/walk/07_01.bvh")).unwrap()
    );

    // Third run: everything is there and verified; nothing is fetched.
    let third = fetch(dir.path(), &base).await;
    assert!(third.status.success(), "{}", stderr(&third));
    assert!(
        stderr(&third).contains("(0 fetched now)"),
        "{}",
        stderr(&third)
    );
}

#[test]
fn serve_without_captures_suggests_fetch_sample() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_recoil"))
        .current_dir(dir.path())
        .env_remove("RECOIL_MOCAP_DIR")
        .args(["serve", "--listen", "127.0.0.1:0", "--db"])
        .arg(dir.path().join("none.db"))
        .arg("--mocap-dir")
        .arg(dir.path().join("nothing-here"))
        .output()
        .unwrap();
    let log = stderr(&out);
    assert!(!out.status.success(), "{log}");
    assert!(log.contains("recoil fetch-sample"), "{log}");
}
