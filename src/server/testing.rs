//! Support for tests, benchmarks and `recoil loadgen --self-serve`: a real server on
//! 127.0.0.1:0 over a small index of real clips.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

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

/// The small index of [`small_files`].
pub fn small_index() -> anyhow::Result<Index> {
    data::demo_index(&small_files()?, |_| {})
}

/// A server running in the background on 127.0.0.1:0.
pub struct TestServer {
    pub addr: SocketAddr,
    pub handle: Handle,
    pub index: Arc<IndexHandle>,
    stop: Option<oneshot::Sender<()>>,
    task: Option<JoinHandle<anyhow::Result<()>>>,
}

impl TestServer {
    /// Starts a server over `index` with `config` (its listen address is ignored).
    pub async fn start(index: Index, config: Config) -> anyhow::Result<Self> {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let addr = listener.local_addr()?;
        let index = Arc::new(IndexHandle::new(index));
        let server = Server::new(index.clone(), config);
        let handle = server.handle();
        let (tx, rx) = oneshot::channel();
        let task = tokio::spawn(server.run(listener, None, async {
            let _ = rx.await;
        }));
        Ok(Self {
            addr,
            handle,
            index,
            stop: Some(tx),
            task: Some(task),
        })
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
