//! The `recoil.v1.Recoil` service: thin handlers that validate, call the catalog or hand the
//! stream to its session task.

use std::pin::Pin;
use std::sync::Arc;
use std::time::Duration;

use futures::Stream;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};

use super::proto as pb;
use super::{Shared, auth, catalog, convert, outbox, session};

/// Frames per message when a clip streams as fast as possible.
const CLIP_CHUNK: usize = 256;

/// The service implementation.
#[derive(Clone)]
pub struct Service {
    pub(crate) shared: Arc<Shared>,
}

type BoxStream<T> = Pin<Box<dyn Stream<Item = Result<T, Status>> + Send + 'static>>;

#[tonic::async_trait]
impl pb::recoil_server::Recoil for Service {
    async fn list_skeleton_kinds(
        &self,
        _: Request<pb::ListSkeletonKindsRequest>,
    ) -> Result<Response<pb::ListSkeletonKindsResponse>, Status> {
        let kinds = catalog::kinds(&self.shared.index());
        Ok(Response::new(pb::ListSkeletonKindsResponse {
            kinds: kinds.iter().map(convert::pb_kind).collect(),
        }))
    }

    async fn list_clips(
        &self,
        req: Request<pb::ListClipsRequest>,
    ) -> Result<Response<pb::ListClipsResponse>, Status> {
        let r = req.into_inner();
        let motion = match r.motion {
            0 => None,
            m => Some(convert::motion(m).ok_or_else(|| {
                Status::invalid_argument(format!("motion {m} is not a known motion type"))
            })?),
        };
        let topology = (!r.topology.is_empty()).then_some(r.topology.as_str());
        let clips = catalog::clips(&self.shared.index(), topology, motion);
        Ok(Response::new(pb::ListClipsResponse {
            clips: clips.iter().map(convert::pb_clip).collect(),
        }))
    }

    async fn get_skeleton(
        &self,
        req: Request<pb::GetSkeletonRequest>,
    ) -> Result<Response<pb::Skeleton>, Status> {
        let t = req.into_inner().topology;
        let s = catalog::skeleton(&self.shared.index(), &t)
            .ok_or_else(|| Status::not_found(format!("no skeleton kind {t:?}")))?;
        Ok(Response::new(convert::pb_skeleton(&s)))
    }

    type StreamClipStream = BoxStream<pb::ClipFrames>;

    async fn stream_clip(
        &self,
        req: Request<pb::StreamClipRequest>,
    ) -> Result<Response<Self::StreamClipStream>, Status> {
        let r = req.into_inner();
        let index = self.shared.index();
        let rec = index
            .clips
            .iter()
            .find(|c| c.id == r.clip_id)
            .ok_or_else(|| Status::not_found(format!("no clip {}", r.clip_id)))?;
        let clip = rec.clip.clone();
        let d = clip.duration() as f64;
        let end = if r.end <= 0.0 { d } else { r.end };
        if !(r.start.is_finite()
            && end.is_finite()
            && r.start >= 0.0
            && r.start <= end
            && end <= d + 1e-6)
        {
            return Err(Status::invalid_argument(format!(
                "start {} / end {} must satisfy 0 <= start <= end <= duration {d}",
                r.start, r.end
            )));
        }
        let ft = clip.frame_time as f64;
        let (first, last) = (
            (r.start / ft).round() as usize,
            ((end / ft).round() as usize).min(clip.frames() - 1),
        );
        let realtime = r.pacing != pb::Pacing::AsFastAsPossible as i32;
        let encoding = convert::pose_encoding_of(r.pose_encoding, "pose_encoding")?;
        let (tx, rx) = mpsc::channel(8);
        let shutdown = self.shared.shutdown.clone();
        let clip_id = r.clip_id;
        tokio::spawn(async move {
            let chunk = if realtime { 1 } else { CLIP_CHUNK };
            let mut tick = tokio::time::interval(Duration::from_secs_f64(ft));
            for start in (first..=last).step_by(chunk) {
                if realtime {
                    tokio::select! {
                        _ = tick.tick() => {}
                        _ = super::stopped(shutdown.clone()) => {
                            let _ = tx.send(Err(Status::unavailable("server shutting down"))).await;
                            return;
                        }
                    }
                }
                let poses = (start..(start + chunk).min(last + 1))
                    .map(|f| convert::pb_clip_pose(&clip, f, f as f64 * ft, encoding))
                    .collect();
                let msg = pb::ClipFrames {
                    clip_id,
                    frame_time: clip.frame_time,
                    poses,
                };
                if tx.send(Ok(msg)).await.is_err() {
                    return;
                }
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }

    type SessionStream = BoxStream<pb::ServerMessage>;

    async fn session(
        &self,
        req: Request<Streaming<pb::ClientMessage>>,
    ) -> Result<Response<Self::SessionStream>, Status> {
        let principal = req.extensions().get::<auth::Principal>().cloned();
        let inbound = req.into_inner();
        let (tx, replies) = outbox::outbox(self.shared.limits.send_queue);
        tokio::spawn(session::run(self.shared.clone(), inbound, tx, principal));
        Ok(Response::new(Box::pin(replies)))
    }

    async fn resolve_skeleton(
        &self,
        req: Request<pb::ResolveSkeletonRequest>,
    ) -> Result<Response<pb::SkeletonMapping>, Status> {
        let s = req
            .into_inner()
            .skeleton
            .ok_or_else(|| Status::invalid_argument("skeleton is missing"))?;
        let shared = self.shared.clone();
        // Mapping solves roles against every kind: off the reactor.
        let r = tokio::task::spawn_blocking(move || {
            let snap = shared.snapshot();
            snap.skeletons.resolve(&s, &snap.index())
        })
        .await
        .map_err(|e| Status::internal(format!("resolve task failed: {e}")))??;
        Ok(Response::new(r.mapping.clone()))
    }
}
