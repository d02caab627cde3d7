//! The accept loop: HTTP/1.1 and HTTP/2 (cleartext, one port) through hyper, with what
//! `axum::serve` does not expose: HTTP/2 keepalive pings and a maximum connection age.
//!
//! A connection past its age (± 10 % jitter, so a fleet's connections do not all leave at once)
//! is sent GOAWAY: its open streams go on for the age grace, new streams go elsewhere — through
//! the load balancer, which can then rebalance long-lived gRPC streams. On shutdown every
//! connection is sent GOAWAY and [`serve`] returns once all have closed. With [`Tls`], each
//! connection's handshake runs in its own task, bounded in time.

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
use hyper_util::server::conn::auto::Builder;
use hyper_util::service::TowerToHyperService;
use tokio::net::TcpListener;
use tokio::sync::{mpsc, watch};

use super::config::ServerSection;
use super::tls::Tls;

/// Per-connection settings (`[server]` in the configuration).
#[derive(Clone, Copy, Debug)]
pub struct ConnOptions {
    pub keepalive_interval: Option<Duration>,
    pub keepalive_timeout: Duration,
    pub max_age: Option<Duration>,
    pub age_grace: Duration,
}

impl ConnOptions {
    pub fn from_config(s: &ServerSection) -> Self {
        let secs = |x: f64| (x > 0.0).then(|| Duration::from_secs_f64(x));
        Self {
            keepalive_interval: secs(s.http2_keepalive_interval),
            keepalive_timeout: secs(s.http2_keepalive_timeout).unwrap_or(Duration::from_secs(20)),
            max_age: secs(s.max_connection_age),
            age_grace: Duration::from_secs_f64(s.max_connection_age_grace.max(0.0)),
        }
    }
}

/// Seconds a client gets to finish its TLS handshake.
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

/// Serves `app` on `listener` (over TLS when `tls` is given) until `stopped` resolves, then asks
/// every connection to close and waits until they have.
pub async fn serve(
    listener: TcpListener,
    app: axum::Router,
    opts: ConnOptions,
    tls: Option<Arc<Tls>>,
    stopped: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let mut builder = Builder::new(TokioExecutor::new());
    builder.http1().timer(TokioTimer::new());
    builder
        .http2()
        .timer(TokioTimer::new())
        // WebSockets over HTTP/2 (RFC 8441), as axum::serve does.
        .enable_connect_protocol()
        .keep_alive_interval(opts.keepalive_interval)
        .keep_alive_timeout(opts.keepalive_timeout);
    let (stop_tx, stop_rx) = watch::channel(false);
    // Each connection task holds a sender; all dropped = all closed.
    let (open_tx, mut open_rx) = mpsc::channel::<()>(1);
    tokio::pin!(stopped);
    loop {
        let tcp = tokio::select! {
            r = listener.accept() => match r {
                Ok((tcp, _)) => tcp,
                Err(e) => {
                    // Out of file descriptors and the like: back off instead of spinning.
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
            _ = &mut stopped => break,
        };
        let _ = tcp.set_nodelay(true);
        let conn = Conn {
            builder: builder.clone(),
            app: app.clone(),
            stop: stop_rx.clone(),
            age: opts.max_age.map(jittered),
            grace: opts.age_grace,
        };
        let (open, tls) = (open_tx.clone(), tls.clone());
        tokio::spawn(async move {
            let _open = open;
            match tls {
                None => conn.run(tcp).await,
                Some(tls) => {
                    let acceptor = tls.current();
                    match tokio::time::timeout(HANDSHAKE_TIMEOUT, acceptor.accept(tcp)).await {
                        Ok(Ok(stream)) => conn.run(stream).await,
                        Ok(Err(e)) => tracing::debug!(error = %e, "TLS handshake failed"),
                        Err(_) => tracing::debug!("TLS handshake timed out"),
                    }
                }
            }
        });
    }
    drop(listener);
    let _ = stop_tx.send(true);
    drop(open_tx);
    let _ = open_rx.recv().await;
    Ok(())
}

/// One accepted connection and what it is served with.
struct Conn {
    builder: Builder<TokioExecutor>,
    app: axum::Router,
    stop: watch::Receiver<bool>,
    age: Option<Duration>,
    grace: Duration,
}

impl Conn {
    /// Serves the connection until it closes, shutdown, or its age.
    async fn run<I>(mut self, io: I)
    where
        I: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin + Send + 'static,
    {
        let service = TowerToHyperService::new(self.app);
        let conn = self
            .builder
            .serve_connection_with_upgrades(TokioIo::new(io), service);
        tokio::pin!(conn);
        let aged = tokio::select! {
            _ = conn.as_mut() => return,
            _ = self.stop.wait_for(|s| *s) => false,
            _ = sleep_or_never(self.age) => true,
        };
        conn.as_mut().graceful_shutdown();
        if aged {
            tracing::debug!("connection past its maximum age: GOAWAY sent");
            metrics::counter!("recoil_connections_aged_total").increment(1);
            let _ = tokio::time::timeout(self.grace, conn).await;
        } else {
            let _ = conn.await;
        }
    }
}

async fn sleep_or_never(d: Option<Duration>) {
    match d {
        Some(d) => tokio::time::sleep(d).await,
        None => std::future::pending().await,
    }
}

/// `d` ± 10 %, so connections opened together do not all leave together.
fn jittered(d: Duration) -> Duration {
    d.mul_f64(rand::random_range(0.9..1.1))
}
