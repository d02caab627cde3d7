//! TLS on the serving port: a test CA and server certificate made at run time (rcgen), a real
//! gRPC client over TLS running a session; a plaintext client is refused; the certificate is
//! reloaded (as SIGHUP does) and new connections get the new one.

use std::path::Path;

use recoil::server::client::{SessionClient, pose_of};
use recoil::server::config::Config;
use recoil::server::proto as pb;
use recoil::server::proto::client_message::Msg as In;
use recoil::server::testing::{TestServer, small_index};
use tonic::transport::{Certificate, Channel, ClientTlsConfig};

/// A CA and a certificate it signed for localhost / 127.0.0.1: (CA PEM, cert PEM, key PEM).
fn pki(name: &str) -> (String, String, String) {
    use rcgen::{BasicConstraints, CertificateParams, DnType, IsCa, KeyPair};
    let ca_key = KeyPair::generate().unwrap();
    let mut ca = CertificateParams::new(Vec::<String>::new()).unwrap();
    ca.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca.distinguished_name
        .push(DnType::CommonName, format!("recoil test CA {name}"));
    let ca = ca.self_signed(&ca_key).unwrap();
    let key = KeyPair::generate().unwrap();
    let leaf = CertificateParams::new(vec!["localhost".to_string(), "127.0.0.1".to_string()])
        .unwrap()
        .signed_by(&key, &ca, &ca_key)
        .unwrap();
    (ca.pem(), leaf.pem(), key.serialize_pem())
}

fn write(dir: &Path, cert: &str, key: &str) {
    std::fs::write(dir.join("cert.pem"), cert).unwrap();
    std::fs::write(dir.join("key.pem"), key).unwrap();
}

async fn tls_client(
    addr: std::net::SocketAddr,
    ca: &str,
) -> Result<recoil::server::client::RecoilClient, tonic::transport::Error> {
    let tls = ClientTlsConfig::new()
        .ca_certificate(Certificate::from_pem(ca))
        .domain_name("localhost");
    let ch = Channel::from_shared(format!("https://{addr}"))
        .unwrap()
        .tls_config(tls)?
        .connect()
        .await?;
    Ok(pb::recoil_client::RecoilClient::new(ch))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sessions_run_over_tls_and_the_certificate_reloads() {
    let dir = tempfile::tempdir().unwrap();
    let (ca1, cert1, key1) = pki("one");
    write(dir.path(), &cert1, &key1);
    let mut c = Config::default();
    c.tls.cert = dir.path().join("cert.pem");
    c.tls.key = dir.path().join("key.pem");
    let s = TestServer::start(small_index().await.unwrap(), c)
        .await
        .unwrap();
    let index = s.index.load();
    let rec = &index.clips[0];
    let open = pb::Open {
        topology: rec.topology.clone(),
        mass: 70.0,
        height: 1.75,
        pacing: pb::Pacing::AsFastAsPossible as i32,
        skeleton: None,
        ..Default::default()
    };

    let mut grpc = tls_client(s.addr, &ca1).await.expect("a TLS connection");
    let (mut sess, _) = SessionClient::open(&mut grpc, open.clone()).await.unwrap();
    sess.send(In::Pose(pose_of(&rec.clip, 5, 0.0))).await;
    sess.send(recoil::server::client::perturb(
        1,
        pb::Exertion::Back,
        [0.0, 0.0, 150.0],
        pb::ForceFrame::World,
        0.1,
    ))
    .await;
    assert!(!sess.reaction(1).await.unwrap().continuation.is_empty());

    // Plaintext on the TLS port gets nowhere.
    let mut plain = recoil::server::client::connect(&s.url()).await;
    if let Ok(p) = plain.as_mut() {
        let r = p.list_clips(pb::ListClipsRequest::default()).await;
        assert!(r.is_err(), "a plaintext call succeeded on the TLS port");
    }

    // A new certificate from another CA: after the reload, new connections present it.
    let (ca2, cert2, key2) = pki("two");
    write(dir.path(), &cert2, &key2);
    assert!(s.handle.reload_tls().unwrap());
    let mut again = tls_client(s.addr, &ca2).await.expect("the new certificate");
    let clips = again
        .list_clips(pb::ListClipsRequest::default())
        .await
        .unwrap()
        .into_inner()
        .clips;
    assert_eq!(clips.len(), 3);
    let old_ca = match tls_client(s.addr, &ca1).await {
        Ok(mut c) => c.list_clips(pb::ListClipsRequest::default()).await.is_ok(),
        Err(_) => false,
    };
    assert!(
        !old_ca,
        "the old certificate is still presented to new connections"
    );
    // The session made before the reload goes on.
    sess.send(recoil::server::client::perturb(
        2,
        pb::Exertion::Back,
        [0.0, 0.0, 150.0],
        pb::ForceFrame::World,
        0.1,
    ))
    .await;
    assert!(!sess.reaction(2).await.unwrap().continuation.is_empty());

    // A broken key file is refused and the current certificate stays.
    std::fs::write(dir.path().join("key.pem"), "not a key").unwrap();
    assert!(s.handle.reload_tls().is_err());
    assert!(tls_client(s.addr, &ca2).await.is_ok());
}

/// A client with `cert`/`key` as its TLS identity (mutual TLS), trusting `ca` for the server.
async fn mtls_client(
    addr: std::net::SocketAddr,
    ca: &str,
    identity: Option<(&str, &str)>,
) -> Result<recoil::server::client::RecoilClient, tonic::transport::Error> {
    let mut tls = ClientTlsConfig::new()
        .ca_certificate(Certificate::from_pem(ca))
        .domain_name("localhost");
    if let Some((cert, key)) = identity {
        tls = tls.identity(tonic::transport::Identity::from_pem(cert, key));
    }
    let ch = Channel::from_shared(format!("https://{addr}"))
        .unwrap()
        .tls_config(tls)?
        .connect()
        .await?;
    Ok(pb::recoil_client::RecoilClient::new(ch))
}

/// Whether a listing call gets through with this identity (a refused handshake fails either
/// the connection or, with TLS 1.3, the first call).
async fn served(addr: std::net::SocketAddr, ca: &str, identity: Option<(&str, &str)>) -> bool {
    match mtls_client(addr, ca, identity).await {
        Ok(mut c) => c.list_clips(pb::ListClipsRequest::default()).await.is_ok(),
        Err(_) => false,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mutual_tls_refuses_clients_without_a_certificate_from_the_client_ca() {
    let dir = tempfile::tempdir().unwrap();
    let (server_ca, cert, key) = pki("server");
    write(dir.path(), &cert, &key);
    // Client certificates: one from the client CA, one from a CA the server does not know.
    let (client_ca, good_cert, good_key) = pki("clients");
    let (_, bad_cert, bad_key) = pki("strangers");
    std::fs::write(dir.path().join("clients.pem"), &client_ca).unwrap();
    let mut c = Config::default();
    c.tls.cert = dir.path().join("cert.pem");
    c.tls.key = dir.path().join("key.pem");
    c.tls.client_ca = dir.path().join("clients.pem");
    let s = TestServer::start(small_index().await.unwrap(), c.clone())
        .await
        .unwrap();

    // A certificate signed by the client CA: a whole session.
    let mut grpc = mtls_client(s.addr, &server_ca, Some((&good_cert, &good_key)))
        .await
        .expect("a client with a good certificate connects");
    let index = s.index.load();
    let rec = &index.clips[0];
    let open = pb::Open {
        topology: rec.topology.clone(),
        mass: 70.0,
        height: 1.75,
        pacing: pb::Pacing::AsFastAsPossible as i32,
        skeleton: None,
        ..Default::default()
    };
    let (mut sess, _) = SessionClient::open(&mut grpc, open).await.unwrap();
    sess.send(In::Pose(pose_of(&rec.clip, 5, 0.0))).await;
    sess.send(recoil::server::client::perturb(
        1,
        pb::Exertion::Back,
        [0.0, 0.0, 150.0],
        pb::ForceFrame::World,
        0.1,
    ))
    .await;
    assert!(!sess.reaction(1).await.unwrap().continuation.is_empty());

    // No certificate, or one from another CA: refused at the handshake.
    assert!(
        !served(s.addr, &server_ca, None).await,
        "a client without a certificate was served"
    );
    assert!(
        !served(s.addr, &server_ca, Some((&bad_cert, &bad_key))).await,
        "a certificate from an unknown CA was served"
    );
    // Even the probes want a certificate: a raw HTTP/1.1 request on the TLS port gets nothing.
    assert!(
        recoil::server::testing::http_get(s.addr, "/healthz")
            .await
            .is_err()
    );

    // The client CA reloads with the certificate: after it, the strangers' CA is the one
    // trusted, and the session opened before goes on.
    let (strangers_ca, other_cert, other_key) = pki("strangers two");
    std::fs::write(dir.path().join("clients.pem"), &strangers_ca).unwrap();
    assert!(s.handle.reload_tls().unwrap());
    assert!(served(s.addr, &server_ca, Some((&other_cert, &other_key))).await);
    assert!(!served(s.addr, &server_ca, Some((&good_cert, &good_key))).await);
    sess.send(recoil::server::client::perturb(
        2,
        pb::Exertion::Back,
        [0.0, 0.0, 150.0],
        pb::ForceFrame::World,
        0.1,
    ))
    .await;
    assert!(!sess.reaction(2).await.unwrap().continuation.is_empty());

    // Bad configuration is a clear error.
    std::fs::write(dir.path().join("clients.pem"), "no certificates here").unwrap();
    let e = format!("{:#}", s.handle.reload_tls().unwrap_err());
    assert!(e.contains("tls.client_ca"), "{e}");
    let mut no_tls = c.tls.clone();
    no_tls.cert = Default::default();
    no_tls.key = Default::default();
    let e = recoil::server::tls::Tls::from_config(&no_tls)
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("tls.client_ca needs tls.cert and tls.key"),
        "{e}"
    );
}
