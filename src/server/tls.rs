//! TLS on the serving port (rustls): the certificate chain and key come from PEM files named in
//! `[tls]`, and are read again on SIGHUP ([`Tls::reload`]) — connections already open keep the
//! certificate they were made with, new ones get the new one. ALPN offers HTTP/2 (gRPC) and
//! HTTP/1.1 (probes, the JSON API, WebSockets) on the one port. No paths: plaintext, the
//! loopback default.
//!
//! With `tls.client_ca`, TLS is mutual: the handshake asks for a client certificate and refuses
//! any client whose certificate does not chain to one of that file's CAs (or that sends none).
//! The CA file is read again on reload with the certificate and key.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context as _, bail};
use arc_swap::ArcSwap;
use rustls_pki_types::pem::PemObject as _;
use rustls_pki_types::{CertificateDer, PrivateKeyDer};
use tokio_rustls::TlsAcceptor;
use tokio_rustls::rustls::ServerConfig;

use super::config::TlsSection;

/// The server's TLS acceptor, swappable.
pub struct Tls {
    cert: PathBuf,
    key: PathBuf,
    /// CA(s) of client certificates; empty = none asked for.
    client_ca: PathBuf,
    acceptor: ArcSwap<TlsAcceptor>,
}

impl Tls {
    /// TLS per the configuration, or `None` when no certificate is configured.
    pub fn from_config(c: &TlsSection) -> anyhow::Result<Option<Arc<Self>>> {
        match (c.cert.as_os_str().is_empty(), c.key.as_os_str().is_empty()) {
            (true, true) if !c.client_ca.as_os_str().is_empty() => {
                bail!("tls.client_ca needs tls.cert and tls.key: client certificates need TLS")
            }
            (true, true) => Ok(None),
            (false, false) => {
                let acceptor = acceptor(&c.cert, &c.key, &c.client_ca)?;
                Ok(Some(Arc::new(Self {
                    cert: c.cert.clone(),
                    key: c.key.clone(),
                    client_ca: c.client_ca.clone(),
                    acceptor: ArcSwap::from_pointee(acceptor),
                })))
            }
            _ => bail!("tls.cert and tls.key go together: set both or neither"),
        }
    }

    /// The acceptor for the next connection.
    pub fn current(&self) -> Arc<TlsAcceptor> {
        self.acceptor.load_full()
    }

    /// Whether clients must present a certificate.
    pub fn mutual(&self) -> bool {
        !self.client_ca.as_os_str().is_empty()
    }

    /// Reads the certificate, key and client CA again; on error the old ones stay.
    pub fn reload(&self) -> anyhow::Result<()> {
        let a = acceptor(&self.cert, &self.key, &self.client_ca)?;
        self.acceptor.store(Arc::new(a));
        tracing::info!(cert = %self.cert.display(), "TLS certificate reloaded");
        Ok(())
    }
}

fn acceptor(cert: &Path, key: &Path, client_ca: &Path) -> anyhow::Result<TlsAcceptor> {
    let chain = CertificateDer::pem_file_iter(cert)
        .with_context(|| format!("tls.cert {}", cert.display()))?
        .collect::<Result<Vec<_>, _>>()
        .with_context(|| format!("tls.cert {}: not PEM certificates", cert.display()))?;
    if chain.is_empty() {
        bail!("tls.cert {}: no certificate in it", cert.display());
    }
    let key = PrivateKeyDer::from_pem_file(key)
        .with_context(|| format!("tls.key {}: no PEM private key", key.display()))?;
    let provider = Arc::new(tokio_rustls::rustls::crypto::aws_lc_rs::default_provider());
    let builder = ServerConfig::builder_with_provider(provider.clone())
        .with_safe_default_protocol_versions()
        .context("TLS protocol versions")?;
    let builder = if client_ca.as_os_str().is_empty() {
        builder.with_no_client_auth()
    } else {
        builder.with_client_cert_verifier(client_verifier(client_ca, provider)?)
    };
    let mut config = builder
        .with_single_cert(chain, key)
        .context("tls.cert and tls.key do not make a certificate")?;
    config.alpn_protocols = vec![b"h2".to_vec(), b"http/1.1".to_vec()];
    Ok(TlsAcceptor::from(Arc::new(config)))
}

/// Verifies client certificates against the CA certificates in `path` (PEM).
fn client_verifier(
    path: &Path,
    provider: Arc<tokio_rustls::rustls::crypto::CryptoProvider>,
) -> anyhow::Result<Arc<dyn tokio_rustls::rustls::server::danger::ClientCertVerifier>> {
    use tokio_rustls::rustls::RootCertStore;
    use tokio_rustls::rustls::server::WebPkiClientVerifier;
    let cas = CertificateDer::pem_file_iter(path)
        .with_context(|| format!("tls.client_ca {}", path.display()))?
        .collect::<Result<Vec<_>, _>>()
        .with_context(|| format!("tls.client_ca {}: not PEM certificates", path.display()))?;
    if cas.is_empty() {
        bail!("tls.client_ca {}: no certificate in it", path.display());
    }
    let mut roots = RootCertStore::empty();
    for ca in cas {
        roots
            .add(ca)
            .with_context(|| format!("tls.client_ca {}: not a CA certificate", path.display()))?;
    }
    WebPkiClientVerifier::builder_with_provider(Arc::new(roots), provider)
        .build()
        .with_context(|| format!("tls.client_ca {}", path.display()))
}
