//! The load generator's side of a session: the same `Session` stream as
//! [`crate::server::client::SessionClient`], but its replies are read the way a latency probe
//! needs them: which message arrived, for which push, with how many poses. The poses
//! themselves are skipped over, not decoded.
//!
//! Decoding every quaternion of 2,000 sessions' replies (49 predicted and 62 continuation poses
//! a push, each joint a nested message) was a quarter of the load generator's CPU, on the same
//! two cores the server under test runs on. Every byte still arrives and is framed and checked
//! by HTTP/2 and gRPC; each pose's length prefix is still read, so a truncated or malformed
//! reply is still an error.

use prost::Message;
use prost::bytes::{Buf, BufMut};
use prost::encoding::{DecodeContext, WireType, message, skip_field, uint64};
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::transport::Channel;
use tonic::{Status, Streaming};

use crate::server::client::{MAX_REPLY_BYTES, authorized};
use crate::server::codec::ProtoCodec;
use crate::server::proto as pb;

/// What a server message was, as far as the load generator cares.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Kind {
    /// Anything else (a retrieval summary, a WebSocket-only error frame), or nothing.
    #[default]
    Other,
    Opened,
    Predicted,
    Continuation,
}

/// A server message read for its kind, event and pose count
/// (`recoil.v1.ServerMessage`, its `Predicted` and `Continuation` read by [`Frames`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Reply {
    pub kind: Kind,
    pub event_id: u64,
    pub poses: u32,
}

/// `Predicted` or `Continuation`: the event id (field 1) and how many poses (the repeated
/// field `poses_tag`) it holds.
#[derive(Default)]
struct Frames {
    poses_tag: u32,
    event_id: u64,
    poses: u32,
}

/// Field numbers of `recoil.v1.ServerMessage` and of the poses in its frame messages.
const OPENED: u32 = 1;
const PREDICTED: u32 = 2;
const CONTINUATION: u32 = 4;
const PREDICTED_POSES: u32 = 3;
const CONTINUATION_POSES: u32 = 5;

impl Message for Frames {
    fn encode_raw(&self, _: &mut impl BufMut) {
        unreachable!("read only")
    }

    fn merge_field(
        &mut self,
        tag: u32,
        wire_type: WireType,
        buf: &mut impl Buf,
        ctx: DecodeContext,
    ) -> Result<(), prost::DecodeError> {
        if tag == 1 {
            return uint64::merge(wire_type, &mut self.event_id, buf, ctx);
        }
        if tag == self.poses_tag && wire_type == WireType::LengthDelimited {
            self.poses += 1;
        }
        skip_field(wire_type, tag, buf, ctx)
    }

    fn encoded_len(&self) -> usize {
        0
    }

    fn clear(&mut self) {
        (self.event_id, self.poses) = (0, 0);
    }
}

impl Message for Reply {
    /// Replies are only read: the load generator never sends one.
    fn encode_raw(&self, _: &mut impl BufMut) {
        unreachable!("read only")
    }

    fn merge_field(
        &mut self,
        tag: u32,
        wire_type: WireType,
        buf: &mut impl Buf,
        ctx: DecodeContext,
    ) -> Result<(), prost::DecodeError> {
        let (kind, poses_tag) = match tag {
            PREDICTED => (Kind::Predicted, PREDICTED_POSES),
            CONTINUATION => (Kind::Continuation, CONTINUATION_POSES),
            OPENED => (Kind::Opened, 0),
            _ => (Kind::Other, 0),
        };
        self.kind = kind;
        if poses_tag == 0 {
            return skip_field(wire_type, tag, buf, ctx);
        }
        let mut f = Frames {
            poses_tag,
            ..Default::default()
        };
        message::merge(wire_type, &mut f, buf, ctx)?;
        (self.event_id, self.poses) = (f.event_id, f.poses);
        Ok(())
    }

    fn encoded_len(&self) -> usize {
        0
    }

    fn clear(&mut self) {
        *self = Self::default();
    }
}

/// One open `Session` stream of the load generator.
pub struct LoadSession {
    tx: mpsc::Sender<pb::ClientMessage>,
    rx: Streaming<Reply>,
}

impl LoadSession {
    /// Opens a stream on `channel`, sends `open` and waits for the server's `opened`.
    pub async fn open(
        channel: &Channel,
        open: pb::Open,
        token: Option<&str>,
    ) -> Result<Self, Status> {
        use tonic::codegen::http::uri::PathAndQuery;
        let mut grpc =
            tonic::client::Grpc::new(channel.clone()).max_decoding_message_size(MAX_REPLY_BYTES);
        grpc.ready()
            .await
            .map_err(|e| Status::unavailable(format!("connection not ready: {e}")))?;
        let (tx, rx) = mpsc::channel(64);
        let mut req = authorized(ReceiverStream::new(rx), token)?;
        req.extensions_mut()
            .insert(tonic::GrpcMethod::new("recoil.v1.Recoil", "Session"));
        let path = PathAndQuery::from_static("/recoil.v1.Recoil/Session");
        let codec = ProtoCodec::<pb::ClientMessage, Reply>::default();
        let rx = grpc.streaming(req, path, codec).await?.into_inner();
        let mut s = Self { tx, rx };
        s.send(pb::client_message::Msg::Open(open)).await;
        match s.next().await? {
            Some(r) if r.kind == Kind::Opened => Ok(s),
            other => Err(Status::internal(format!("expected opened, got {other:?}"))),
        }
    }

    /// Sends a message; false when the stream is gone.
    pub async fn send(&self, m: pb::client_message::Msg) -> bool {
        self.tx
            .send(pb::ClientMessage { msg: Some(m) })
            .await
            .is_ok()
    }

    /// The next server message; `Ok(None)` when the stream ended with OK.
    pub async fn next(&mut self) -> Result<Option<Reply>, Status> {
        self.rx.message().await
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(joints: usize) -> pb::Pose {
        pb::Pose {
            time: 1.5,
            root: Some(pb::Vec3 {
                x: 1.0,
                y: 0.9,
                z: -2.0,
            }),
            rotations: vec![
                pb::Quat {
                    x: 0.1,
                    y: 0.2,
                    z: 0.3,
                    w: 0.9,
                };
                joints
            ],
            ..Default::default()
        }
    }

    /// [`pose`] with its rotations packed.
    fn packed(joints: usize) -> pb::Pose {
        pb::Pose {
            rotations: Vec::new(),
            rotation_xyzw: [0.1, 0.2, 0.3, 0.9].repeat(joints),
            ..pose(joints)
        }
    }

    fn read(m: pb::server_message::Msg) -> Result<Reply, prost::DecodeError> {
        let bytes = pb::ServerMessage { msg: Some(m) }.encode_to_vec();
        Reply::decode(bytes.as_slice())
    }

    #[test]
    fn a_reply_reads_as_its_kind_event_and_pose_count() {
        use pb::server_message::Msg;
        let c = read(Msg::Continuation(pb::Continuation {
            event_id: 7,
            frame_time: 1.0 / 30.0,
            offset: 30,
            total: 62,
            poses: vec![pose(22); 31],
            last: true,
        }))
        .unwrap();
        assert_eq!(
            c,
            Reply {
                kind: Kind::Continuation,
                event_id: 7,
                poses: 31
            }
        );
        let p = read(Msg::Predicted(pb::Predicted {
            event_id: 1 << 40,
            frame_time: 1.0 / 30.0,
            poses: vec![pose(43); 49],
        }))
        .unwrap();
        assert_eq!(
            (p.kind, p.event_id, p.poses),
            (Kind::Predicted, 1 << 40, 49)
        );
        // Packed rotations are skipped over the same way.
        let p = read(Msg::Predicted(pb::Predicted {
            event_id: 9,
            frame_time: 1.0 / 30.0,
            poses: vec![packed(22); 48],
        }))
        .unwrap();
        assert_eq!((p.kind, p.event_id, p.poses), (Kind::Predicted, 9, 48));
        let o = read(Msg::Opened(pb::Opened {
            session_id: "s".into(),
            joints: 22,
            ..Default::default()
        }))
        .unwrap();
        assert_eq!(o.kind, Kind::Opened);
        let r = read(Msg::Retrieval(pb::Retrieval {
            event_id: 3,
            clip_name: "02_01".into(),
            ..Default::default()
        }))
        .unwrap();
        assert_eq!(r.kind, Kind::Other);
    }

    #[test]
    fn a_truncated_reply_is_an_error() {
        let bytes = pb::ServerMessage {
            msg: Some(pb::server_message::Msg::Continuation(pb::Continuation {
                event_id: 7,
                poses: vec![pose(22); 4],
                ..Default::default()
            })),
        }
        .encode_to_vec();
        for cut in [bytes.len() - 1, bytes.len() / 2, 3] {
            assert!(Reply::decode(&bytes[..cut]).is_err(), "cut at {cut}");
        }
    }
}
