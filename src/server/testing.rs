//! Support for tests, benchmarks and `recoil loadgen --self-serve`: a real server on
//! 127.0.0.1:0 over a small index of real clips.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::Context as _;
use tokio::sync::oneshot;
use tokio::task::JoinHandle;

use super::config::Config;
use super::{Handle, Server, data};
use crate::engine::index::{Index, IndexHandle};
use crate::labels::MotionType;

/// Three CMU clips of subject 02 (one skeleton kind): a walk, a run, a jump.
pub fn small_files() -> anyhow::Result<Vec<(PathBuf, MotionType)>> {
    let dir = crate::mocap::data_dir().context("no MoCap data (set RECOIL_MOCAP_DIR)")?;
    Ok(vec![
        (dir.join("cmu/walk/02_01.bvh"), MotionType::Walk),
        (dir.join("cmu/run/02_03.bvh"), MotionType::Run),
        (dir.join("cmu/jump/02_04.bvh"), MotionType::Jump),
    ])
}

/// The small index of [`small_files`], built through the store: a manifest labelling three
/// made-up pushes per clip (frames 40, 80, 120; labels cycling through every exertion, strength
/// and direction), ingested into a temporary SQLite file and loaded back.
pub async fn small_index() -> anyhow::Result<Index> {
    static N: AtomicUsize = AtomicUsize::new(0);
    let db = std::env::temp_dir().join(format!(
        "recoil-test-{}-{}.db",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    small_database(&db).await?;
    let pool = crate::store::open(&db).await?;
    let index = crate::store::load::load_index(&pool).await?;
    pool.close().await;
    for ext in ["", "-wal", "-shm"] {
        let _ = std::fs::remove_file(format!("{}{ext}", db.display()));
    }
    Ok(index)
}

/// Writes the database behind [`small_index`] to `db` (for tests that start `recoil serve`).
pub async fn small_database(db: &std::path::Path) -> anyhow::Result<()> {
    database_of(db, small_files()?).await
}

/// A database of `files` labelled the way [`small_index`] is.
pub async fn database_of(
    db: &std::path::Path,
    files: Vec<(PathBuf, MotionType)>,
) -> anyhow::Result<()> {
    use crate::labels::{Direction, Exertion, Strength};
    use crate::mocap::manifest::{ClipEntry, Manifest, PerturbationLabel};
    let mut n = 0usize;
    let clips = files
        .into_iter()
        .map(|(path, motion)| {
            let perturbations = [40, 80, 120]
                .into_iter()
                .map(|frame| {
                    let (e, s, d) = (
                        Exertion::ALL[n % 4],
                        Strength::ALL[(n / 4) % 3],
                        Direction::ALL[(n / 2) % 4],
                    );
                    n += 1;
                    let impulse = s.nominal_impulse();
                    let f = d.unit_force() * impulse / 0.1;
                    PerturbationLabel {
                        frame,
                        exertion: e,
                        strength: s,
                        direction: d,
                        force: f.to_array(),
                        duration: 0.1,
                        impulse,
                        seed: None,
                    }
                })
                .collect();
            ClipEntry {
                path,
                motion: Some(motion),
                skip_frames: Some(1),
                perturbations,
                ..Default::default()
            }
        })
        .collect();
    let manifest = Manifest {
        clips,
        ..Default::default()
    };
    let files = crate::store::ingest::manifest_files(&manifest);
    let pool = crate::store::open(db).await?;
    let opts = crate::store::ingest::IngestOptions {
        manifest: Some(manifest),
        ..Default::default()
    };
    let report = crate::store::ingest::ingest(
        &pool,
        &files,
        &opts,
        Arc::new(crate::store::ingest::NoProgress),
    )
    .await?;
    pool.close().await;
    anyhow::ensure!(
        report.failed.is_empty(),
        "ingest failed: {:?}",
        report.failed
    );
    Ok(())
}

/// The same clips without a database, for callers that want no SQLite (see
/// [`data::demo_index`]).
pub fn small_index_no_db() -> anyhow::Result<Index> {
    data::demo_index(&small_files()?, |_| {})
}

/// A server running in the background on 127.0.0.1:0.
pub struct TestServer {
    pub addr: SocketAddr,
    /// The metrics/admin address, when `server.admin_listen` was set (bound as given, so
    /// "127.0.0.1:0" gets a free port).
    pub admin_addr: Option<SocketAddr>,
    pub handle: Handle,
    /// The index the server started with (after a reload, see `handle.snapshot()`).
    pub index: Arc<IndexHandle>,
    stop: Option<oneshot::Sender<()>>,
    task: Option<JoinHandle<anyhow::Result<()>>>,
}

impl TestServer {
    /// Starts a server over `index` with `config` (its listen address is ignored).
    pub async fn start(index: Index, config: Config) -> anyhow::Result<Self> {
        Self::start_server(index, config, None, "127.0.0.1:0".parse()?).await
    }

    /// [`TestServer::start`] on a given loopback address (a server restarted where another
    /// one ran, for clients that reconnect).
    pub async fn start_at(index: Index, config: Config, addr: SocketAddr) -> anyhow::Result<Self> {
        anyhow::ensure!(addr.ip().is_loopback(), "tests listen on loopback only");
        Self::start_server(index, config, None, addr).await
    }

    async fn start_server(
        index: Index,
        config: Config,
        sha256: Option<String>,
        at: SocketAddr,
    ) -> anyhow::Result<Self> {
        let listener = tokio::net::TcpListener::bind(at).await?;
        let addr = listener.local_addr()?;
        let admin = match config.admin_addr()? {
            Some(a) => Some(tokio::net::TcpListener::bind(a).await?),
            None => None,
        };
        let admin_addr = admin.as_ref().map(|l| l.local_addr()).transpose()?;
        let index = Arc::new(IndexHandle::new(index));
        let mut server = Server::new(index.clone(), config);
        if let Some(h) = sha256 {
            server = server.with_sha256(h);
        }
        if let Some(l) = admin {
            server = server.with_admin_listener(l);
        }
        let handle = server.handle();
        let (tx, rx) = oneshot::channel();
        let task = tokio::spawn(server.run(listener, None, async {
            let _ = rx.await;
        }));
        Ok(Self {
            addr,
            admin_addr,
            handle,
            index,
            stop: Some(tx),
            task: Some(task),
        })
    }

    /// Starts a server over the database file `db` (which `reload` reads again), named by its
    /// sha256 as `recoil serve` does.
    pub async fn start_with_database(
        db: &std::path::Path,
        mut config: Config,
    ) -> anyhow::Result<Self> {
        config.data.database = db.to_path_buf();
        let pool = crate::store::open(db).await?;
        let index = crate::store::load::load_index(&pool).await;
        pool.close().await;
        let sha256 = super::snapshot::verified_sha256(db).await?;
        Self::start_server(index?, config, Some(sha256), "127.0.0.1:0".parse()?).await
    }

    /// `http://127.0.0.1:PORT`.
    pub fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    /// Signals shutdown without waiting.
    pub fn signal_shutdown(&mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
    }

    /// Signals shutdown and waits for the server to finish.
    pub async fn shutdown(mut self) -> anyhow::Result<()> {
        self.signal_shutdown();
        match self.task.take() {
            Some(t) => t.await?,
            None => Ok(()),
        }
    }
}

impl Drop for TestServer {
    fn drop(&mut self) {
        self.signal_shutdown();
    }
}

/// A minimal HTTP/1.1 GET (tests have no HTTP client crate): status code and body.
pub async fn http_get(addr: SocketAddr, path: &str) -> anyhow::Result<(u16, String)> {
    http_request(addr, "GET", path).await
}

/// A minimal HTTP/1.1 POST with an empty body: status code and body.
pub async fn http_post(addr: SocketAddr, path: &str) -> anyhow::Result<(u16, String)> {
    http_request(addr, "POST", path).await
}

/// A minimal HTTP/1.1 GET with `Authorization: Bearer TOKEN`: status code and body.
pub async fn http_get_bearer(
    addr: SocketAddr,
    path: &str,
    token: &str,
) -> anyhow::Result<(u16, String)> {
    http_request_with(
        addr,
        "GET",
        path,
        &format!("Authorization: Bearer {token}\r\n"),
    )
    .await
}

/// A minimal HTTP/1.1 POST (empty body) with `Authorization: Bearer TOKEN`.
pub async fn http_post_bearer(
    addr: SocketAddr,
    path: &str,
    token: &str,
) -> anyhow::Result<(u16, String)> {
    http_request_with(
        addr,
        "POST",
        path,
        &format!("Authorization: Bearer {token}\r\n"),
    )
    .await
}

/// A minimal HTTP/1.1 POST of `body`: status code and body (as text).
pub async fn http_post_body(
    addr: SocketAddr,
    path: &str,
    body: &[u8],
) -> anyhow::Result<(u16, String)> {
    http_request_body(addr, "POST", path, "", body).await
}

async fn http_request(addr: SocketAddr, method: &str, path: &str) -> anyhow::Result<(u16, String)> {
    http_request_with(addr, method, path, "").await
}

async fn http_request_with(
    addr: SocketAddr,
    method: &str,
    path: &str,
    headers: &str,
) -> anyhow::Result<(u16, String)> {
    http_request_body(addr, method, path, headers, &[]).await
}

async fn http_request_body(
    addr: SocketAddr,
    method: &str,
    path: &str,
    headers: &str,
    body: &[u8],
) -> anyhow::Result<(u16, String)> {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut s = tokio::net::TcpStream::connect(addr).await?;
    let req = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\n{headers}Content-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    s.write_all(req.as_bytes()).await?;
    s.write_all(body).await?;
    let mut buf = Vec::new();
    s.read_to_end(&mut buf).await?;
    let text = String::from_utf8_lossy(&buf).into_owned();
    let (head, body) = text.split_once("\r\n\r\n").context("no HTTP header end")?;
    let code = head
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .context("no status code")?;
    let body = if head
        .to_ascii_lowercase()
        .contains("transfer-encoding: chunked")
    {
        dechunk(body)
    } else {
        body.to_string()
    };
    Ok((code, body))
}

fn dechunk(mut s: &str) -> String {
    let mut out = String::new();
    while let Some((size, rest)) = s.split_once("\r\n") {
        let n = usize::from_str_radix(size.trim(), 16).unwrap_or(0);
        if n == 0 || rest.len() < n {
            break;
        }
        out.push_str(&rest[..n]);
        s = rest[n..].trim_start_matches("\r\n");
    }
    out
}

/// The value of an unlabelled Prometheus sample (`name value`), or 0 when absent.
pub fn metric(page: &str, name: &str) -> f64 {
    page.lines()
        .filter(|l| !l.starts_with('#'))
        .find_map(|l| {
            let (k, v) = l.rsplit_once(' ')?;
            (k == name).then(|| v.parse().ok()).flatten()
        })
        .unwrap_or(0.0)
}
