//! Typed, layered server configuration: `config/default.toml` (compiled in) → an optional file →
//! `RECOIL_*` environment variables (`__` between section and key) → command-line flags.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use figment::Figment;
use figment::providers::{Env, Format, Serialized, Toml};
use serde::{Deserialize, Serialize};

/// The defaults, as shipped in `config/default.toml`.
pub const DEFAULT_TOML: &str = include_str!("../../config/default.toml");

/// Everything `recoil serve` can be told.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub server: ServerSection,
    pub limits: Limits,
    /// The engine's parameters ([`crate::engine::EngineConfig`]).
    pub engine: crate::engine::EngineConfig,
    pub data: DataSection,
    pub tls: TlsSection,
    pub auth: AuthSection,
}

/// Bearer-token authentication (see [`super::auth`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuthSection {
    /// File of salted token hashes; empty = no authentication.
    pub tokens_file: PathBuf,
}

/// TLS on the serving port; both paths empty = plaintext.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsSection {
    /// PEM certificate chain (leaf first).
    pub cert: PathBuf,
    /// PEM private key.
    pub key: PathBuf,
    /// PEM certificates of the CA(s) that sign client certificates; set = mutual TLS (a client
    /// without such a certificate is refused at the handshake). Empty = no client certificates.
    pub client_ca: PathBuf,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServerSection {
    /// gRPC + HTTP address.
    pub listen: SocketAddr,
    /// Separate HTTP address ("" = same port as gRPC).
    pub http_listen: String,
    /// Address serving `/metrics` and `/admin/*` alone ("" = they stay on the HTTP side).
    pub admin_listen: String,
    /// Seconds streams get to finish on shutdown.
    pub shutdown_grace: f64,
    /// Tokio worker threads (0 = one per core).
    pub worker_threads: usize,
    /// Seconds `/readyz` reports draining (503) after SIGTERM before open streams are told to
    /// close, so a load balancer stops routing first.
    pub drain_seconds: f64,
    /// Seconds between HTTP/2 keepalive pings on an idle connection (0 = none).
    pub http2_keepalive_interval: f64,
    /// Seconds a keepalive ping may wait for its answer before the connection is closed.
    pub http2_keepalive_timeout: f64,
    /// Seconds after which a connection is asked to go away (HTTP/2 GOAWAY), so clients
    /// reconnect and a load balancer can rebalance them (0 = no limit).
    pub max_connection_age: f64,
    /// Seconds a connection past its age keeps for its open streams before it is closed.
    pub max_connection_age_grace: f64,
}

fn default_brownout_in_flight() -> usize {
    16
}

/// Per-server and per-session limits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    pub max_sessions: usize,
    pub max_message_bytes: usize,
    pub max_poses_per_second: f64,
    pub max_events_per_second: f64,
    /// Seconds.
    pub idle_timeout: f64,
    /// Pushes in flight across the server (queued or being computed); more are shed.
    pub max_pushes_in_flight: usize,
    /// Threads that compute reactions (0 = one per core); pushes beyond them wait in their
    /// sessions' queues, bounded by `max_pushes_in_flight`.
    pub engine_threads: usize,
    /// Pushes in flight (this one counted) above which a push's guessed future is matched to
    /// the nearest capture alone (`engine.predict.library_consensus` taken as 1): cheaper under
    /// load, a little less accurate. 0: never.
    #[serde(default = "default_brownout_in_flight")]
    pub brownout_in_flight: usize,
    /// Milliseconds a shed client is told to wait before it retries (`grpc-retry-pushback-ms`).
    pub shed_retry_ms: u64,
    /// Replies a session queues for a client that is not reading before it is cut.
    pub send_queue: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataSection {
    pub database: PathBuf,
    pub mocap_dir: String,
    pub build_if_missing: bool,
}

impl Default for Config {
    /// The shipped defaults.
    fn default() -> Self {
        Figment::from(Toml::string(DEFAULT_TOML))
            .extract()
            .expect("config/default.toml is valid")
    }
}

impl Config {
    /// Merges the layers: defaults, `file` (if any), `RECOIL_*` variables, then `overrides`
    /// (flags, as a partial `{section: {key: value}}` map; absent keys leave lower layers).
    pub fn load(
        file: Option<&Path>,
        overrides: &toml::Table,
    ) -> Result<Config, Box<figment::Error>> {
        let mut f = Figment::from(Toml::string(DEFAULT_TOML));
        if let Some(p) = file {
            f = f.merge(Toml::file_exact(p));
        }
        f.merge(
            Env::prefixed("RECOIL_")
                .filter(|k| k.as_str().contains("__"))
                .split("__"),
        )
        .merge(Serialized::defaults(overrides))
        .extract()
        .map_err(Box::new)
    }

    /// The merged configuration as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// The separate HTTP address, when one is configured.
    pub fn http_addr(&self) -> Result<Option<SocketAddr>, std::net::AddrParseError> {
        let s = self.server.http_listen.trim();
        if s.is_empty() {
            Ok(None)
        } else {
            s.parse().map(Some)
        }
    }

    /// The separate metrics/admin address, when one is configured.
    pub fn admin_addr(&self) -> anyhow::Result<Option<SocketAddr>> {
        let s = self.server.admin_listen.trim();
        if s.is_empty() {
            return Ok(None);
        }
        s.parse().map(Some).map_err(|e| {
            anyhow::anyhow!("server.admin_listen {s:?} is not an address like 127.0.0.1:9090 ({e})")
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_parse_and_flags_override() {
        let d = Config::default();
        assert_eq!(d.limits.max_sessions, 4096);
        let mut o = toml::Table::new();
        let mut limits = toml::Table::new();
        limits.insert("max_sessions".into(), 7.into());
        o.insert("limits".into(), limits.into());
        let c = Config::load(None, &o).unwrap();
        assert_eq!(c.limits.max_sessions, 7);
        assert_eq!(c.server, d.server);
        let back: Config = toml::from_str(&c.to_toml()).unwrap();
        assert_eq!(back, c);
        // The shipped file documents the engine's own defaults.
        assert_eq!(d.engine, crate::engine::EngineConfig::default());
    }
}
