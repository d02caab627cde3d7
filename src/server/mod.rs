//! The network edge: gRPC (tonic) and HTTP (axum) on one tokio runtime and one port, and the
//! only module where proto types live (conversions in [`convert`]).
//!
//! [`run`] serves on a bound listener until a shutdown future resolves, then stops accepting,
//! ends open streams with UNAVAILABLE and waits for them up to the grace period.

pub mod baseline;
pub mod catalog;
pub mod client;
pub mod config;
pub mod convert;
pub mod data;
mod grpc;
mod http;
pub mod limits;
pub mod plots;
mod session;
pub mod skeletons;
pub mod telemetry;
pub mod testing;
mod web;
pub mod ws;

use crate::engine;

use std::future::Future;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::Context as _;
use tokio::net::TcpListener;
use tokio::sync::watch;

use crate::engine::index::IndexHandle;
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
    pub(crate) engine: Arc<Engine>,
    pub(crate) index: Arc<IndexHandle>,
    pub(crate) limits: Limits,
    pub(crate) registry: Arc<limits::Registry>,
    pub(crate) shutdown: watch::Receiver<bool>,
    pub(crate) ready: AtomicBool,
    pub(crate) metrics: metrics_exporter_prometheus::PrometheusHandle,
    /// Client skeletons mapped onto the database, by hash.
    pub(crate) skeletons: skeletons::Resolver,
}

impl Shared {
    /// Open sessions now.
    pub fn active_sessions(&self) -> usize {
        self.registry.active()
    }
}

/// A server ready to run: its shared state exists before it serves, so callers (tests, the
/// CLI) can watch it through a [`Handle`].
pub struct Server {
    shared: Arc<Shared>,
    stop: watch::Sender<bool>,
    config: Config,
}

/// A cheap view of a running server's state.
#[derive(Clone)]
pub struct Handle(Arc<Shared>);

impl Handle {
    /// Open sessions now.
    pub fn active_sessions(&self) -> usize {
        self.0.active_sessions()
    }
}

impl Server {
    pub fn new(index: Arc<IndexHandle>, config: Config) -> Self {
        let (stop, stop_rx) = watch::channel(false);
        let shared = Arc::new(Shared {
            engine: Arc::new(Engine::new(index.clone(), config.engine.clone())),
            index,
            limits: config.limits.clone(),
            registry: limits::Registry::new(config.limits.max_sessions),
            shutdown: stop_rx,
            ready: AtomicBool::new(true),
            metrics: telemetry::handle(),
            skeletons: Default::default(),
        });
        Self {
            shared,
            stop,
            config,
        }
    }

    pub fn handle(&self) -> Handle {
        Handle(self.shared.clone())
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
        let (health, health_service) = tonic_health::server::health_reporter();
        health
            .set_serving::<proto::recoil_server::RecoilServer<grpc::Service>>()
            .await;
        let app = routes(
            shared.clone(),
            health_service,
            self.config.limits.max_message_bytes,
        )?;
        let http_app = http::router(shared.clone());
        let app = if http_listener.is_some() {
            app
        } else {
            app.merge(http_app.clone())
        };
        tracing::info!(addr = %listener.local_addr()?, "serving gRPC and HTTP");
        let rx = &shared.shutdown;
        let grpc = tokio::spawn(serve(listener, app, stopped(rx.clone())));
        let http_task =
            http_listener.map(|l| tokio::spawn(serve(l, http_app, stopped(rx.clone()))));
        shutdown.await;
        tracing::info!(active = shared.active_sessions(), "shutting down");
        shared
            .ready
            .store(false, std::sync::atomic::Ordering::Release);
        health
            .set_not_serving::<proto::recoil_server::RecoilServer<grpc::Service>>()
            .await;
        let _ = self.stop.send(true);
        let grace = Duration::from_secs_f64(self.config.server.shutdown_grace.max(0.0));
        let drained = tokio::time::timeout(grace, async {
            let _ = grpc.await;
            if let Some(h) = http_task {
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

async fn serve(
    listener: TcpListener,
    app: axum::Router,
    stopped: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    use axum::serve::ListenerExt;
    let listener = listener.tap_io(|tcp| {
        let _ = tcp.set_nodelay(true);
    });
    axum::serve(listener, app)
        .with_graceful_shutdown(stopped)
        .await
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
