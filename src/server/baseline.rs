//! The plainest server of recoil's proto, for measuring what the transport itself costs: it
//! decodes every message as recoil does, opens every session, and answers every push at once
//! with canned frames of the same sizes as a real reply (49 predicted, 62 continuation poses,
//! every field set, so the same bytes too), with no engine behind it. `recoil baseline-server`
//! runs it; `recoil loadgen --versus-baseline` loads it and recoil side by side (sending both
//! the same frames) and prints the ratio.

use std::pin::Pin;
use std::sync::Arc;

use futures::Stream;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};

use super::convert::{self, PoseEncoding};
use super::proto as pb;
use super::proto::client_message::Msg as In;
use super::proto::server_message::Msg as Out;

/// Poses of a canned predicted reply.
pub const PREDICTED: usize = 49;
/// Poses of a canned continuation.
pub const CONTINUATION: usize = 62;
/// Frames of the one canned clip.
const CLIP_FRAMES: usize = 300;
const FRAME_TIME: f32 = 1.0 / 30.0;

/// Canned answers, built once.
struct Canned {
    joints: usize,
    /// The canned pose with one Quat message a joint.
    pose: pb::Pose,
    /// The same pose packed (`Pose.rotation_xyzw`).
    packed: pb::Pose,
}

/// The baseline service.
#[derive(Clone)]
pub struct Baseline {
    canned: Arc<Canned>,
}

impl Baseline {
    /// A baseline whose poses have `joints` joints (a LAFAN1 skeleton has 22).
    pub fn new(joints: usize) -> Self {
        // A rotation and a root with every component set, so a canned pose is as many bytes as
        // a captured one (protobuf leaves zero fields out: identity rotations would be a quarter
        // of the size).
        let q = glam::Quat::from_xyzw(0.1, -0.2, 0.3, 0.9).normalize();
        let root = glam::Vec3::new(0.4, 0.9, -1.3);
        let pose = |e| convert::pb_pose_of(0.0, root, &vec![q; joints], e);
        Self {
            canned: Arc::new(Canned {
                joints,
                pose: pose(PoseEncoding::Messages),
                packed: pose(PoseEncoding::Packed),
            }),
        }
    }

    /// The gRPC service, to add to a tonic server.
    pub fn service(self) -> pb::recoil_server::RecoilServer<Self> {
        pb::recoil_server::RecoilServer::new(self)
    }

    fn poses(&self, n: usize, encoding: PoseEncoding) -> Vec<pb::Pose> {
        let pose = match encoding {
            PoseEncoding::Messages => &self.canned.pose,
            PoseEncoding::Packed => &self.canned.packed,
        };
        (0..n)
            .map(|k| pb::Pose {
                time: k as f64 * FRAME_TIME as f64,
                ..pose.clone()
            })
            .collect()
    }

    fn info(&self) -> pb::ClipInfo {
        pb::ClipInfo {
            id: 1,
            name: "baseline".into(),
            topology: "baseline".into(),
            motion: pb::MotionType::Walk as i32,
            frames: CLIP_FRAMES as u32,
            frame_time: FRAME_TIME,
            duration: (CLIP_FRAMES - 1) as f32 * FRAME_TIME,
            events: 0,
            mass: 70.0,
            height: 1.78,
        }
    }
}

type BoxStream<T> = Pin<Box<dyn Stream<Item = Result<T, Status>> + Send + 'static>>;

#[tonic::async_trait]
impl pb::recoil_server::Recoil for Baseline {
    async fn list_skeleton_kinds(
        &self,
        _: Request<pb::ListSkeletonKindsRequest>,
    ) -> Result<Response<pb::ListSkeletonKindsResponse>, Status> {
        Ok(Response::new(pb::ListSkeletonKindsResponse::default()))
    }

    async fn list_clips(
        &self,
        _: Request<pb::ListClipsRequest>,
    ) -> Result<Response<pb::ListClipsResponse>, Status> {
        Ok(Response::new(pb::ListClipsResponse {
            clips: vec![self.info()],
        }))
    }

    async fn get_skeleton(
        &self,
        _: Request<pb::GetSkeletonRequest>,
    ) -> Result<Response<pb::Skeleton>, Status> {
        Err(Status::unimplemented(
            "the baseline server has no skeletons",
        ))
    }

    type StreamClipStream = BoxStream<pb::ClipFrames>;

    async fn stream_clip(
        &self,
        req: Request<pb::StreamClipRequest>,
    ) -> Result<Response<Self::StreamClipStream>, Status> {
        let encoding = convert::pose_encoding_of(req.get_ref().pose_encoding, "pose_encoding")?;
        let msg = pb::ClipFrames {
            clip_id: 1,
            frame_time: FRAME_TIME,
            poses: self.poses(CLIP_FRAMES, encoding),
        };
        Ok(Response::new(Box::pin(futures::stream::iter([Ok(msg)]))))
    }

    type SessionStream = BoxStream<pb::ServerMessage>;

    async fn session(
        &self,
        req: Request<Streaming<pb::ClientMessage>>,
    ) -> Result<Response<Self::SessionStream>, Status> {
        let mut inbound = req.into_inner();
        let (tx, rx) = mpsc::channel(32);
        let me = self.clone();
        tokio::spawn(async move {
            let send = |m: Out| {
                let tx = tx.clone();
                async move {
                    tx.send(Ok(pb::ServerMessage { msg: Some(m) }))
                        .await
                        .is_ok()
                }
            };
            // The replies' encoding, as the session's Open asks (an unknown value: messages).
            let mut encoding = PoseEncoding::Messages;
            while let Ok(Some(m)) = inbound.message().await {
                let ok = match m.msg {
                    Some(In::Open(o)) => {
                        encoding = convert::pose_encoding(&o).unwrap_or_default();
                        send(Out::Opened(pb::Opened {
                            session_id: "baseline".into(),
                            joints: me.canned.joints as u32,
                            ..Default::default()
                        }))
                        .await
                    }
                    Some(In::Perturb(p)) => {
                        send(Out::Predicted(pb::Predicted {
                            event_id: p.event_id,
                            frame_time: FRAME_TIME,
                            poses: me.poses(PREDICTED, encoding),
                        }))
                        .await
                            && send(Out::Continuation(pb::Continuation {
                                event_id: p.event_id,
                                frame_time: FRAME_TIME,
                                offset: 0,
                                total: CONTINUATION as u32,
                                poses: me.poses(CONTINUATION, encoding),
                                last: true,
                            }))
                            .await
                    }
                    _ => true,
                };
                if !ok {
                    break;
                }
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }

    async fn resolve_skeleton(
        &self,
        _: Request<pb::ResolveSkeletonRequest>,
    ) -> Result<Response<pb::SkeletonMapping>, Status> {
        Err(Status::unimplemented(
            "the baseline server maps no skeletons",
        ))
    }
}

/// Serves the baseline on `listener` until the process ends, on the same transport stack as
/// recoil (tonic routes under axum, TCP_NODELAY), so the difference is recoil's own work.
pub async fn serve(listener: tokio::net::TcpListener, joints: usize) -> anyhow::Result<()> {
    let app = tonic::service::Routes::new(Baseline::new(joints).service()).into_axum_router();
    let conn = super::listen::ConnOptions::from_config(&super::config::Config::default().server);
    super::listen::serve(listener, app, conn, None, futures::future::pending()).await?;
    Ok(())
}
