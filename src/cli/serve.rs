//! `recoil serve`: load (or build) the database, then serve gRPC + HTTP until SIGTERM / Ctrl-C;
//! SIGHUP reloads the database file (see [`crate::server::snapshot`]), the TLS certificate and
//! the tokens file.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Context as _;

use crate::engine::index::IndexHandle;
use crate::server::{self, config::Config, data};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// A TOML file layered over config/default.toml.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// gRPC + HTTP address (server.listen).
    #[arg(long)]
    pub listen: Option<String>,
    /// Separate HTTP address (server.http_listen).
    #[arg(long)]
    pub http_listen: Option<String>,
    /// Address for /metrics and /admin/* alone (server.admin_listen).
    #[arg(long)]
    pub admin_listen: Option<String>,
    /// SQLite database (data.database).
    #[arg(long)]
    pub db: Option<PathBuf>,
    /// MoCap folder to build the sample database from (data.mocap_dir).
    #[arg(long)]
    pub mocap_dir: Option<PathBuf>,
    /// Maximum concurrent sessions (limits.max_sessions).
    #[arg(long)]
    pub max_sessions: Option<usize>,
    /// Print the merged configuration as TOML and exit.
    #[arg(long)]
    pub print_config: bool,
}

impl Args {
    /// The flags as a partial configuration (only the ones given).
    fn overrides(&self) -> toml::Table {
        let mut t = toml::Table::new();
        let mut put = |section: &str, key: &str, v: toml::Value| {
            t.entry(section)
                .or_insert_with(|| toml::Table::new().into())
                .as_table_mut()
                .expect("a table")
                .insert(key.into(), v);
        };
        if let Some(v) = &self.listen {
            put("server", "listen", v.clone().into());
        }
        if let Some(v) = &self.http_listen {
            put("server", "http_listen", v.clone().into());
        }
        if let Some(v) = &self.admin_listen {
            put("server", "admin_listen", v.clone().into());
        }
        if let Some(v) = &self.db {
            put("data", "database", v.display().to_string().into());
        }
        if let Some(v) = &self.mocap_dir {
            put("data", "mocap_dir", v.display().to_string().into());
        }
        if let Some(v) = self.max_sessions {
            put("limits", "max_sessions", (v as i64).into());
        }
        t
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let config =
        Config::load(args.config.as_deref(), &args.overrides()).context("configuration")?;
    if args.print_config {
        print!("{}", config.to_toml());
        return Ok(ExitCode::SUCCESS);
    }
    let mut rt = tokio::runtime::Builder::new_multi_thread();
    if config.server.worker_threads > 0 {
        rt.worker_threads(config.server.worker_threads);
    }
    let rt = rt.enable_all().build().context("tokio runtime")?;
    rt.block_on(serve(config))?;
    Ok(ExitCode::SUCCESS)
}

async fn serve(config: Config) -> anyhow::Result<()> {
    // Configuration errors first, before the database is built or loaded.
    let admin_addr = config.admin_addr()?;
    let index = data::load(&config, true).await?;
    eprintln!(
        "recoil: {} clips, {} events, {} skeleton kinds",
        index.clips.len(),
        index.events.len(),
        index.skeletons.len()
    );
    let listener = tokio::net::TcpListener::bind(config.server.listen)
        .await
        .with_context(|| format!("binding {}", config.server.listen))?;
    let http = match config.http_addr()? {
        Some(a) => Some(
            tokio::net::TcpListener::bind(a)
                .await
                .with_context(|| format!("binding {a}"))?,
        ),
        None => None,
    };
    let admin = match admin_addr {
        Some(a) => Some(
            tokio::net::TcpListener::bind(a)
                .await
                .with_context(|| format!("binding server.admin_listen {a}"))?,
        ),
        None => None,
    };
    let sha256 = server::snapshot::verified_sha256(&config.data.database).await?;
    eprintln!("recoil: database sha256 {sha256}");
    // The signal handlers are installed before the address is announced: a supervisor (or a
    // test) that signals the server as soon as it knows where it serves must find them there,
    // not the default action (SIGTERM and SIGHUP end the process at once).
    let shutdown = shutdown_signal();
    let hangups = hangup_signal();
    eprintln!("recoil: serving gRPC + HTTP on {}", listener.local_addr()?);
    let mut server =
        server::Server::new(Arc::new(IndexHandle::new(index)), config).with_sha256(sha256);
    if let Some(a) = admin {
        eprintln!("recoil: serving /metrics and /admin on {}", a.local_addr()?);
        server = server.with_admin_listener(a);
    }
    let hup = tokio::spawn(reload_on_hangup(server.handle(), hangups));
    let r = server.run(listener, http, shutdown).await;
    hup.abort();
    r
}

/// The SIGHUP handler, installed when called (`None` where there is none).
#[cfg(unix)]
fn hangup_signal() -> Option<tokio::signal::unix::Signal> {
    use tokio::signal::unix::{SignalKind, signal};
    signal(SignalKind::hangup()).ok()
}
#[cfg(not(unix))]
fn hangup_signal() -> Option<()> {
    None
}

/// Reloads the database on every SIGHUP (`hangups`, from [`hangup_signal`]); a refused file is
/// logged and the old one goes on.
#[cfg(unix)]
async fn reload_on_hangup(handle: server::Handle, hangups: Option<tokio::signal::unix::Signal>) {
    let Some(mut hup) = hangups else {
        return;
    };
    while hup.recv().await.is_some() {
        match handle.reload_tls() {
            Ok(true) => eprintln!("recoil: SIGHUP: TLS certificate reloaded"),
            Ok(false) => {}
            Err(e) => eprintln!("recoil: SIGHUP: TLS reload refused: {e:#}"),
        }
        match handle.reload_tokens() {
            Ok(Some(n)) => eprintln!("recoil: SIGHUP: tokens file reloaded ({n} tokens)"),
            Ok(None) => {}
            Err(e) => eprintln!("recoil: SIGHUP: {e:#}"),
        }
        match handle.reload().await {
            Ok(r) => eprintln!(
                "recoil: SIGHUP: database {} ({} clips, {} events{})",
                r.sha256,
                r.clips,
                r.events,
                if r.changed { "" } else { ", unchanged" }
            ),
            Err(e) => eprintln!("recoil: SIGHUP: reload refused: {e:#}"),
        }
    }
}

#[cfg(not(unix))]
async fn reload_on_hangup(_handle: server::Handle, _hangups: Option<()>) {}

/// Resolves on Ctrl-C (SIGINT) or SIGTERM. The handlers are installed when this is called, not
/// when the future is first polled.
#[cfg(unix)]
fn shutdown_signal() -> impl std::future::Future<Output = ()> {
    use tokio::signal::unix::{SignalKind, signal};
    let (interrupt, term) = (
        signal(SignalKind::interrupt()).ok(),
        signal(SignalKind::terminate()).ok(),
    );
    let wait = |s: Option<tokio::signal::unix::Signal>| async move {
        match s {
            Some(mut s) => {
                s.recv().await;
            }
            None => std::future::pending().await,
        }
    };
    async move {
        tokio::select! { _ = wait(interrupt) => {}, _ = wait(term) => {} }
    }
}

/// Resolves on Ctrl-C.
#[cfg(not(unix))]
fn shutdown_signal() -> impl std::future::Future<Output = ()> {
    async {
        let _ = tokio::signal::ctrl_c().await;
    }
}
