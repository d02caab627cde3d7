//! The client side of the `Session` stream, for `recoil client`, `recoil loadgen` and tests:
//! open a stream, send messages, collect each perturbation's full reply.

use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::transport::Channel;
use tonic::{Status, Streaming};

pub use super::convert::PoseEncoding;
use super::proto as pb;
use super::proto::client_message::Msg as In;
use super::proto::server_message::Msg as Out;
use crate::mocap::Clip;

pub type RecoilClient = pb::recoil_client::RecoilClient<Channel>;

/// Largest server message a client decodes (bytes): a long reply of a many-joint skeleton at a
/// high frame rate, with room to spare.
pub const MAX_REPLY_BYTES: usize = 64 << 20;

/// The generated client on `ch`, decoding replies up to [`MAX_REPLY_BYTES`].
pub fn client_on(ch: Channel) -> RecoilClient {
    pb::recoil_client::RecoilClient::new(ch).max_decoding_message_size(MAX_REPLY_BYTES)
}

/// Connects to `url` (e.g. `http://127.0.0.1:50051`).
pub async fn connect(url: &str) -> Result<RecoilClient, tonic::transport::Error> {
    let ch = Channel::from_shared(url.to_string())
        .expect("a valid URL")
        .tcp_nodelay(true)
        .connect()
        .await?;
    Ok(client_on(ch))
}

/// How to reach a server over TLS and who to be: the CA that signed its certificate, the name
/// it is checked against, and a client certificate for mutual TLS.
#[derive(Clone, Debug, Default)]
pub struct TlsOptions {
    /// PEM CA certificate(s) trusted for the server's certificate.
    pub ca: Option<std::path::PathBuf>,
    /// Name the server's certificate must carry (default: the URL's host).
    pub domain: Option<String>,
    /// PEM client certificate chain and its key (mutual TLS).
    pub identity: Option<(std::path::PathBuf, std::path::PathBuf)>,
}

/// Connects to `url` with `tls` (an `https://` URL needs a CA, or the server's certificate must
/// chain to one the CA file holds); plaintext `http://` when `tls` is `None`.
pub async fn connect_with(url: &str, tls: Option<&TlsOptions>) -> anyhow::Result<RecoilClient> {
    Ok(client_on(channel_with(url, tls).await?))
}

/// The channel [`connect_with`] wraps in the generated client (for calls made with another
/// codec, as `recoil loadgen` reads its replies).
pub async fn channel_with(url: &str, tls: Option<&TlsOptions>) -> anyhow::Result<Channel> {
    use anyhow::Context as _;
    use tonic::transport::{Certificate, ClientTlsConfig, Identity};
    let Some(t) = tls else {
        return Ok(Channel::from_shared(url.to_string())
            .with_context(|| format!("{url:?} is not a URL"))?
            .tcp_nodelay(true)
            .connect()
            .await?);
    };
    let mut cfg = ClientTlsConfig::new();
    if let Some(ca) = &t.ca {
        let pem = std::fs::read(ca).with_context(|| format!("CA file {}", ca.display()))?;
        cfg = cfg.ca_certificate(Certificate::from_pem(pem));
    }
    if let Some(d) = &t.domain {
        cfg = cfg.domain_name(d.clone());
    }
    if let Some((cert, key)) = &t.identity {
        let c = std::fs::read(cert).with_context(|| format!("client cert {}", cert.display()))?;
        let k = std::fs::read(key).with_context(|| format!("client key {}", key.display()))?;
        cfg = cfg.identity(Identity::from_pem(c, k));
    }
    let ch = Channel::from_shared(url.to_string())
        .with_context(|| format!("{url:?} is not a URL"))?
        .tcp_nodelay(true)
        .tls_config(cfg)
        .context("TLS configuration")?
        .connect()
        .await
        .with_context(|| format!("connecting to {url} over TLS"))?;
    Ok(ch)
}

/// `msg` as a request carrying `Authorization: Bearer TOKEN` when a token is given.
pub fn authorized<T>(msg: T, token: Option<&str>) -> Result<tonic::Request<T>, Status> {
    let mut req = tonic::Request::new(msg);
    if let Some(t) = token {
        let v = format!("Bearer {t}")
            .parse()
            .map_err(|_| Status::invalid_argument("the token is not a valid header value"))?;
        req.metadata_mut().insert("authorization", v);
    }
    Ok(req)
}

/// Whether a session that ended with `st` may simply be opened again (with backoff): the
/// server is going away or shedding (UNAVAILABLE, RESOURCE_EXHAUSTED with a retry hint), the call
/// raced a GOAWAY (CANCELLED), or the replica behind a proxy died mid-stream (nginx then
/// reports INTERNAL "h2 protocol error"). Other codes mean the request itself is wrong.
pub fn retryable(st: &Status) -> bool {
    use tonic::Code;
    match st.code() {
        Code::Unavailable | Code::Cancelled => true,
        Code::ResourceExhausted => st.metadata().contains_key("grpc-retry-pushback-ms"),
        Code::Internal => st.message().contains("h2 protocol error"),
        _ => false,
    }
}

/// An open Session stream.
pub struct SessionClient {
    tx: mpsc::Sender<pb::ClientMessage>,
    rx: Streaming<pb::ServerMessage>,
}

/// Everything the server sent for one perturbation.
#[derive(Clone, Debug, Default)]
pub struct ReactionReply {
    pub predicted: Option<pb::Predicted>,
    pub retrieval: Option<pb::Retrieval>,
    pub continuation: Vec<pb::Pose>,
    pub frame_time: f32,
}

impl SessionClient {
    /// Opens a stream without sending anything yet.
    pub async fn start(client: &mut RecoilClient) -> Result<Self, Status> {
        Self::start_with_token(client, None).await
    }

    /// Opens a stream with a bearer token (when given), without sending anything yet.
    pub async fn start_with_token(
        client: &mut RecoilClient,
        token: Option<&str>,
    ) -> Result<Self, Status> {
        let (tx, rx) = mpsc::channel(64);
        let req = authorized(ReceiverStream::new(rx), token)?;
        let rx = client.session(req).await?.into_inner();
        Ok(Self { tx, rx })
    }

    /// [`SessionClient::open`] with a bearer token (when given).
    pub async fn open_with_token(
        client: &mut RecoilClient,
        open: pb::Open,
        token: Option<&str>,
    ) -> Result<(Self, pb::Opened), Status> {
        let mut s = Self::start_with_token(client, token).await?;
        s.send(In::Open(open)).await;
        match s.next().await? {
            Some(Out::Opened(o)) => Ok((s, o)),
            other => Err(Status::internal(format!("expected opened, got {other:?}"))),
        }
    }

    /// Opens a stream and a session; returns the server's `opened`.
    pub async fn open(
        client: &mut RecoilClient,
        open: pb::Open,
    ) -> Result<(Self, pb::Opened), Status> {
        let mut s = Self::start(client).await?;
        s.send(In::Open(open)).await;
        match s.next().await? {
            Some(Out::Opened(o)) => Ok((s, o)),
            other => Err(Status::internal(format!("expected opened, got {other:?}"))),
        }
    }

    /// Sends a message; false when the stream is gone.
    pub async fn send(&self, m: In) -> bool {
        self.tx
            .send(pb::ClientMessage { msg: Some(m) })
            .await
            .is_ok()
    }

    /// Sends a message as is (tests send malformed ones).
    pub async fn send_raw(&self, m: pb::ClientMessage) -> bool {
        self.tx.send(m).await.is_ok()
    }

    /// The next server message; `Ok(None)` when the stream ended with OK.
    pub async fn next(&mut self) -> Result<Option<Out>, Status> {
        loop {
            match self.rx.message().await? {
                None => return Ok(None),
                Some(pb::ServerMessage { msg: Some(m) }) => return Ok(Some(m)),
                Some(_) => continue,
            }
        }
    }

    /// Reads until the continuation of `event_id` is complete.
    pub async fn reaction(&mut self, event_id: u64) -> Result<ReactionReply, Status> {
        let mut r = ReactionReply::default();
        loop {
            match self.next().await? {
                None => return Err(Status::unknown("stream ended before the reaction")),
                Some(Out::Predicted(p)) if p.event_id == event_id => r.predicted = Some(p),
                Some(Out::Retrieval(q)) if q.event_id == event_id => r.retrieval = Some(q),
                Some(Out::Continuation(c)) if c.event_id == event_id => {
                    r.frame_time = c.frame_time;
                    r.continuation.extend(c.poses);
                    if c.last {
                        return Ok(r);
                    }
                }
                Some(_) => {}
            }
        }
    }

    /// Reads until the stream ends; the final status (`Ok` when it ended cleanly).
    pub async fn finish(&mut self) -> Result<(), Status> {
        while self.next().await?.is_some() {}
        Ok(())
    }

    /// Closes the client's half of the stream.
    pub fn close(self) -> Streaming<pb::ServerMessage> {
        self.rx
    }
}

/// Frame `f` of a clip as a pose at `time` seconds (one Quat message a joint).
pub fn pose_of(clip: &Clip, f: usize, time: f64) -> pb::Pose {
    pose_encoded(clip, f, time, PoseEncoding::Messages)
}

/// [`pose_of`] with the rotations in `encoding`.
pub fn pose_encoded(clip: &Clip, f: usize, time: f64, encoding: PoseEncoding) -> pb::Pose {
    super::convert::pb_clip_pose(clip, f, time, encoding)
}

/// A pose's rotations, whichever form the server sent them in.
pub fn rotations(p: &pb::Pose) -> Vec<glam::Quat> {
    super::convert::pb_rotations(p)
}

/// A perturbation message.
pub fn perturb(
    event_id: u64,
    exertion: pb::Exertion,
    force: [f32; 3],
    frame: pb::ForceFrame,
    duration: f32,
) -> In {
    In::Perturb(pb::Perturb {
        event_id,
        target: Some(pb::perturb::Target::Exertion(exertion as i32)),
        force: Some(pb::Vec3 {
            x: force[0],
            y: force[1],
            z: force[2],
        }),
        frame: frame as i32,
        duration,
        intended_path: Vec::new(),
    })
}

/// Received poses as a clip of `skeleton` (for writing BVH).
pub fn to_clip(
    skeleton: std::sync::Arc<crate::mocap::Skeleton>,
    frame_time: f32,
    poses: &[pb::Pose],
) -> Clip {
    let mut clip = Clip {
        skeleton,
        frame_time,
        root_translation: Vec::with_capacity(poses.len()),
        rotations: Vec::new(),
        translations: None,
    };
    for p in poses {
        let r = p.root.unwrap_or_default();
        clip.root_translation.push(glam::Vec3::new(r.x, r.y, r.z));
        clip.rotations.extend(rotations(p));
    }
    clip
}

/// A skeleton (metres, Y-up) as the `Open.skeleton` / `ResolveSkeleton` message, with its
/// standing reference pose when it has one.
pub fn client_skeleton(skel: &crate::mocap::Skeleton) -> pb::ClientSkeleton {
    pb::ClientSkeleton {
        joints: skel
            .names
            .iter()
            .enumerate()
            .map(|(i, n)| pb::Joint {
                name: n.clone(),
                parent: skel.parents[i].map_or(-1, |p| p as i32),
                offset: Some(super::convert::pb_vec3(skel.offsets[i])),
            })
            .collect(),
        reference: skel
            .reference
            .iter()
            .flatten()
            .map(|&q| super::convert::pb_quat(q))
            .collect(),
    }
}
