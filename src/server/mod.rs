//! The network edge: gRPC (tonic) and HTTP (axum) on one tokio runtime and one port, and the
//! only module where proto types live (conversions in [`convert`]).
//!
//! [`run`] serves on a bound listener until a shutdown future resolves; then `/readyz` reports
//! draining for `server.drain_seconds` while sessions go on, then the server stops accepting,
//! ends open streams with UNAVAILABLE and waits for them up to the grace period.
//!
//! The database is served as a [`Snapshot`]: an index, the engine over it, and the file's
//! content hash. [`Handle::reload`] (SIGHUP, `POST /admin/reload`) swaps in a new one
//! atomically; a session keeps the snapshot it opened on until it ends.

pub mod auth;
pub mod baseline;
pub mod catalog;
pub mod client;
pub mod codec;
pub mod config;
pub mod convert;
pub mod data;
mod grpc;
mod http;
mod import;
pub mod limits;
mod listen;
pub mod outbox;
pub mod plots;
mod session;
pub mod skeletons;
pub mod snapshot;
pub mod telemetry;
pub mod testing;
pub mod tls;
mod web;
pub mod ws;

use crate::engine;

use std::future::Future;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::Context as _;
use arc_swap::ArcSwap;
use tokio::net::TcpListener;
use tokio::sync::watch;

use crate::engine::index::{Index, IndexHandle};
use config::{Config, Limits};
use engine::Engine;

/// Generated protobuf and tonic code for `recoil.v1`.
#[allow(clippy::all, missing_docs)]
pub mod proto {
    tonic::include_proto!("recoil.v1");
    /// The encoded descriptor set of `proto/recoil/v1`, for reflection.
    pub const FILE_DESCRIPTOR_SET: &[u8] =
        tonic::include_file_descriptor_set!("recoil_v1_descriptor");
}

/// State every handler shares.
pub struct Shared {
    /// The database being served; new sessions and every listing call take the current one.
    pub(crate) current: ArcSwap<Snapshot>,
    pub(crate) engine_config: engine::EngineConfig,
    pub(crate) limits: Limits,
    pub(crate) registry: Arc<limits::Registry>,
    pub(crate) pushes: limits::PushGate,
    /// The threads that compute reactions.
    pub(crate) engine_pool: limits::EnginePool,
    pub(crate) shutdown: watch::Receiver<bool>,
    /// False from the moment shutdown starts (the drain), so `/readyz` says so first.
    pub(crate) ready: AtomicBool,
    pub(crate) metrics: metrics_exporter_prometheus::PrometheusHandle,
    /// The database file `reload` reads (`data.database`).
    pub(crate) database: PathBuf,
    /// One reload at a time.
    pub(crate) reloading: tokio::sync::Mutex<()>,
    /// TLS on the serving port, when configured (set when the server starts).
    pub(crate) tls: std::sync::OnceLock<Arc<tls::Tls>>,
    /// Bearer tokens, when `auth.tokens_file` is set (set when the server starts).
    pub(crate) tokens: std::sync::OnceLock<Arc<auth::TokenStore>>,
}

/// One database as served: its index (through the engine), the engine, and where it came from.
pub struct Snapshot {
    pub engine: Arc<Engine>,
    /// sha256 of the database file as loaded (hex), or "" when it did not come from a file.
    pub sha256: String,
    /// Client skeletons mapped onto this snapshot's kinds, by hash.
    pub(crate) skeletons: skeletons::Resolver,
}

impl Snapshot {
    /// Builds the pooled subsets now when the engine may search them
    /// (`build_pooled_if_searched`), so no push pays for them (~17 M instructions on the
    /// sample database).
    pub fn new(engine: Arc<Engine>, sha256: String) -> Self {
        build_pooled_if_searched(&engine.config, &engine.index.load());
        Self {
            engine,
            sha256,
            skeletons: Default::default(),
        }
    }

    /// The snapshot's index.
    pub fn index(&self) -> Arc<Index> {
        self.engine.index.load()
    }
}

/// [`Index::pooled`], built now when an engine configured as `config` may search it
/// (`engine.retrieval.pool_kinds`, or `pool_missing_motion` with more than one kind).
pub(crate) fn build_pooled_if_searched(config: &crate::engine::EngineConfig, index: &Index) {
    let rc = &config.retrieval;
    if rc.pool_kinds || (rc.pool_missing_motion && index.skeletons.len() > 1) {
        index.pooled();
    }
}

impl Shared {
    /// Open sessions now.
    pub fn active_sessions(&self) -> usize {
        self.registry.active()
    }

    /// The snapshot new sessions open on.
    pub fn snapshot(&self) -> Arc<Snapshot> {
        self.current.load_full()
    }

    /// The current snapshot's index.
    pub fn index(&self) -> Arc<Index> {
        self.current.load().index()
    }
}

/// A server ready to run: its shared state exists before it serves, so callers (tests, the
/// CLI) can watch it through a [`Handle`].
pub struct Server {
    shared: Arc<Shared>,
    stop: watch::Sender<bool>,
    config: Config,
    /// The bound metrics/admin address (`server.admin_listen`), when the caller bound it.
    admin: Option<TcpListener>,
}

/// A cheap view of a running server's state.
#[derive(Clone)]
pub struct Handle(Arc<Shared>);

impl Handle {
    /// Open sessions now.
    pub fn active_sessions(&self) -> usize {
        self.0.active_sessions()
    }

    /// Pushes in flight now (queued or being computed).
    pub fn pushes_in_flight(&self) -> usize {
        self.0.pushes.in_flight()
    }

    /// Runs `f` on one of the engine's threads, as a push would (a test occupies them so that
    /// pushes stay in flight); the receiver gets its result.
    pub fn run_on_engine<T: Send + 'static>(
        &self,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> tokio::sync::oneshot::Receiver<Result<T, String>> {
        self.0.engine_pool.run(f)
    }

    /// The snapshot new sessions open on.
    pub fn snapshot(&self) -> Arc<Snapshot> {
        self.0.snapshot()
    }

    /// Loads the database file again (`data.database`) and swaps it in; see [`snapshot::reload`].
    pub async fn reload(&self) -> anyhow::Result<snapshot::Reloaded> {
        snapshot::reload(&self.0).await
    }

    /// Reads the TLS certificate and key again (no-op without TLS); see [`tls::Tls::reload`].
    pub fn reload_tls(&self) -> anyhow::Result<bool> {
        self.0.reload_tls()
    }

    /// Reads the tokens file again: the number of tokens now accepted (`None` without
    /// authentication); see [`auth::TokenStore::reload`].
    pub fn reload_tokens(&self) -> anyhow::Result<Option<usize>> {
        self.0.reload_tokens()
    }
}

impl Shared {
    pub(crate) fn reload_tls(&self) -> anyhow::Result<bool> {
        match self.tls.get() {
            Some(t) => t.reload().map(|_| true),
            None => Ok(false),
        }
    }

    pub(crate) fn reload_tokens(&self) -> anyhow::Result<Option<usize>> {
        let r = match self.tokens.get() {
            Some(t) => t.reload().map(Some),
            None => Ok(None),
        };
        let outcome = if r.is_ok() { "ok" } else { "error" };
        if let Err(e) = &r {
            tracing::error!(error = %format!("{e:#}"), "tokens file refused; the old tokens stay");
        }
        metrics::counter!("recoil_tokens_reloads_total", "outcome" => outcome).increment(1);
        r
    }
}

impl Server {
    /// A server over `index`, a database of unknown hash (see [`Server::with_sha256`]).
    pub fn new(index: Arc<IndexHandle>, config: Config) -> Self {
        let (stop, stop_rx) = watch::channel(false);
        let engine = Arc::new(Engine::new(index, config.engine.clone()));
        let shared = Arc::new(Shared {
            current: ArcSwap::from_pointee(Snapshot::new(engine, String::new())),
            engine_config: config.engine.clone(),
            limits: config.limits.clone(),
            registry: limits::Registry::new(config.limits.max_sessions),
            pushes: limits::PushGate::new(config.limits.max_pushes_in_flight),
            engine_pool: limits::EnginePool::new(config.limits.engine_threads)
                .expect("the engine threads start (limits.engine_threads)"),
            shutdown: stop_rx,
            ready: AtomicBool::new(true),
            metrics: telemetry::handle(),
            database: config.data.database.clone(),
            reloading: Default::default(),
            tls: Default::default(),
            tokens: Default::default(),
        });
        Self {
            shared,
            stop,
            config,
            admin: None,
        }
    }

    /// Names the served database's content hash (for `/readyz` and `/metrics`).
    pub fn with_sha256(self, sha256: String) -> Self {
        let engine = self.shared.snapshot().engine.clone();
        self.shared
            .current
            .store(Arc::new(Snapshot::new(engine, sha256)));
        self
    }

    pub fn handle(&self) -> Handle {
        Handle(self.shared.clone())
    }

    /// Serves `/metrics` and `/admin/*` on `listener` alone (bound by the caller at
    /// `server.admin_listen`, so it knows the port). Without it, [`Server::run`] binds
    /// `server.admin_listen` itself when that is set.
    pub fn with_admin_listener(mut self, listener: TcpListener) -> Self {
        self.admin = Some(listener);
        self
    }

    /// Serves gRPC + HTTP on `listener` (HTTP on `http_listener` instead, when given) until
    /// `shutdown` resolves; then stops accepting, ends open streams with UNAVAILABLE and waits
    /// for connections to close, at most `server.shutdown_grace` seconds.
    pub async fn run(
        self,
        listener: TcpListener,
        http_listener: Option<TcpListener>,
        shutdown: impl Future<Output = ()> + Send + 'static,
    ) -> anyhow::Result<()> {
        let shared = self.shared;
        telemetry::snapshot_loaded(None, &shared.snapshot().sha256);
        let tls = tls::Tls::from_config(&self.config.tls)?;
        if let Some(t) = &tls {
            let _ = shared.tls.set(t.clone());
        }
        let (health, health_service) = tonic_health::server::health_reporter();
        health
            .set_serving::<proto::recoil_server::RecoilServer<grpc::Service>>()
            .await;
        let app = routes(
            shared.clone(),
            health_service,
            self.config.limits.max_message_bytes,
        )?;
        let admin_listener = match (self.admin, self.config.admin_addr()?) {
            (Some(l), _) => Some(l),
            (None, Some(a)) => Some(
                TcpListener::bind(a)
                    .await
                    .with_context(|| format!("binding server.admin_listen {a}"))?,
            ),
            (None, None) => None,
        };
        let http_app = http::router(shared.clone(), admin_listener.is_none());
        let mut admin_app = admin_listener
            .is_some()
            .then(|| http::admin_router(shared.clone()));
        let mut app = if http_listener.is_some() {
            app
        } else {
            app.merge(http_app.clone()).fallback(http::not_found)
        };
        let mut http_app = http_app;
        let tokens = &self.config.auth.tokens_file;
        if !tokens.as_os_str().is_empty() {
            let t = auth::TokenStore::open(tokens)?;
            let _ = shared.tokens.set(t.clone());
            let layer = || axum::middleware::from_fn_with_state(t.clone(), auth::require);
            app = app.layer(layer());
            http_app = http_app.layer(layer());
            admin_app = admin_app.map(|a| a.layer(layer()));
        }
        tracing::info!(addr = %listener.local_addr()?, tls = tls.is_some(),
            mutual_tls = tls.as_ref().is_some_and(|t| t.mutual()), "serving gRPC and HTTP");
        let rx = &shared.shutdown;
        let conn = listen::ConnOptions::from_config(&self.config.server);
        let grpc = tokio::spawn(listen::serve(
            listener,
            app,
            conn,
            tls.clone(),
            stopped(rx.clone()),
        ));
        let http_task = http_listener.map(|l| {
            tokio::spawn(listen::serve(
                l,
                http_app,
                conn,
                tls.clone(),
                stopped(rx.clone()),
            ))
        });
        let admin_task = match (admin_listener, admin_app) {
            (Some(l), Some(a)) => {
                tracing::info!(addr = %l.local_addr()?, "serving /metrics and /admin");
                Some(tokio::spawn(listen::serve(
                    l,
                    a,
                    conn,
                    tls,
                    stopped(rx.clone()),
                )))
            }
            _ => None,
        };
        shutdown.await;
        // Draining: readiness goes first, so a balancer stops routing while streams go on.
        shared
            .ready
            .store(false, std::sync::atomic::Ordering::Release);
        health
            .set_not_serving::<proto::recoil_server::RecoilServer<grpc::Service>>()
            .await;
        let drain = Duration::from_secs_f64(self.config.server.drain_seconds.max(0.0));
        tracing::info!(active = shared.active_sessions(), ?drain, "draining");
        tokio::time::sleep(drain).await;
        tracing::info!(active = shared.active_sessions(), "shutting down");
        let _ = self.stop.send(true);
        let grace = Duration::from_secs_f64(self.config.server.shutdown_grace.max(0.0));
        let drained = tokio::time::timeout(grace, async {
            let _ = grpc.await;
            for h in [http_task, admin_task].into_iter().flatten() {
                let _ = h.await;
            }
        })
        .await;
        if drained.is_err() {
            tracing::warn!(
                ?grace,
                "connections still open after the grace period; closing them"
            );
        }
        Ok(())
    }
}

/// [`Server::new`] then [`Server::run`].
pub async fn run(
    listener: TcpListener,
    http_listener: Option<TcpListener>,
    index: Arc<IndexHandle>,
    config: Config,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    Server::new(index, config)
        .run(listener, http_listener, shutdown)
        .await
}

/// Resolves once shutdown has been signalled.
pub(crate) async fn stopped(mut rx: watch::Receiver<bool>) {
    let _ = rx.wait_for(|s| *s).await;
}

/// The gRPC services (recoil, health, reflection v1 and v1alpha) as an axum router.
fn routes(
    shared: Arc<Shared>,
    health: tonic_health::pb::health_server::HealthServer<
        impl tonic_health::pb::health_server::Health,
    >,
    max_message: usize,
) -> anyhow::Result<axum::Router> {
    let recoil = proto::recoil_server::RecoilServer::new(grpc::Service { shared })
        .max_decoding_message_size(max_message);
    let reflection = || {
        tonic_reflection::server::Builder::configure()
            .register_encoded_file_descriptor_set(proto::FILE_DESCRIPTOR_SET)
            .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
    };
    let v1 = reflection().build_v1().context("reflection v1")?;
    let v1alpha = reflection().build_v1alpha().context("reflection v1alpha")?;
    Ok(tonic::service::Routes::new(recoil)
        .add_service(health)
        .add_service(v1)
        .add_service(v1alpha)
        .into_axum_router())
}
