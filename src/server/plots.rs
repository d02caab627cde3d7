//! What the viewer draws besides the session: a stored clip's frames as one protobuf
//! `ClipFrames` (`GET /api/v1/clips/{id}/frames`, the message `StreamClip` streams), and the
//! plotted quantities of any stretch of poses (`POST /api/v1/trace`, body a protobuf
//! `ClipFrames` of one skeleton kind's poses; answer [`crate::analysis::trace::Trace`] as JSON).

use std::collections::HashMap;
use std::sync::Arc;

use axum::Json;
use axum::body::Bytes;
use axum::extract::{Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use prost::Message as _;

use super::proto as pb;
use super::{Shared, client, convert};
use crate::analysis::trace;
use crate::physics::body::BodyModel;

/// The most poses one trace request may carry (a minute at 120 Hz).
pub const MAX_TRACE_POSES: usize = 7200;

fn bad(reason: String) -> Response {
    (StatusCode::BAD_REQUEST, format!("{reason}\n")).into_response()
}

/// `GET /api/v1/clips/{id}/frames[?step=N]`: every N-th frame of a stored clip (N >= 1,
/// default 1), times from the clip's first frame.
pub async fn frames(
    State(s): State<Arc<Shared>>,
    Path(id): Path<i64>,
    Query(q): Query<HashMap<String, String>>,
) -> Response {
    let step = match q.get("step").map(|v| v.parse::<usize>()) {
        None => 1,
        Some(Ok(n)) if (1..=1000).contains(&n) => n,
        Some(_) => {
            return bad(format!(
                "step {:?} must be a whole number in [1, 1000]",
                q["step"]
            ));
        }
    };
    let index = s.index();
    let Some(rec) = index.clips.iter().find(|c| c.id == id) else {
        return (StatusCode::NOT_FOUND, format!("no clip {id}\n")).into_response();
    };
    let clip = &rec.clip;
    let ft = clip.frame_time as f64;
    let msg = pb::ClipFrames {
        clip_id: id,
        frame_time: clip.frame_time * step as f32,
        poses: (0..clip.frames())
            .step_by(step)
            .map(|f| convert::pb_clip_pose(clip, f, f as f64 * ft, convert::PoseEncoding::Messages))
            .collect(),
    };
    protobuf(msg.encode_to_vec())
}

fn protobuf(bytes: Vec<u8>) -> Response {
    ([(header::CONTENT_TYPE, "application/x-protobuf")], bytes).into_response()
}

/// `POST /api/v1/trace?topology=T[&mass=KG&height=M]`: per-joint angular momentum (heading
/// frame, 1/6 s samples) and the COM path of the posted poses, for a body of `mass` kg and
/// `height` m (0 or absent: 70 kg, 1.78 m). `T` is a database kind, or `client:HASH` for a
/// skeleton posted to `/api/v1/bvh`. Poses are validated as session poses are.
pub async fn trace(
    State(s): State<Arc<Shared>>,
    Query(q): Query<HashMap<String, String>>,
    body: Bytes,
) -> Response {
    // FK and momenta of up to a minute of poses: off the reactor.
    json_off_reactor("trace", move || trace_of(&s, &q, &body)).await
}

/// Runs `work` on the blocking pool: its value as JSON, its error response as it is, or 500
/// naming `what` if the task itself failed.
pub(super) async fn json_off_reactor<T: serde::Serialize + Send + 'static>(
    what: &str,
    work: impl FnOnce() -> Result<T, Response> + Send + 'static,
) -> Response {
    match tokio::task::spawn_blocking(work).await {
        Ok(Ok(t)) => Json(t).into_response(),
        Ok(Err(r)) => r,
        Err(e) => (
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("{what} task failed: {e}\n"),
        )
            .into_response(),
    }
}

fn number(q: &HashMap<String, String>, key: &str) -> Result<f32, Response> {
    match q.get(key) {
        None => Ok(0.0),
        Some(v) => v
            .parse::<f32>()
            .map_err(|_| bad(format!("{key} {v:?} is not a number"))),
    }
}

fn trace_of(
    s: &Shared,
    q: &HashMap<String, String>,
    body: &[u8],
) -> Result<trace::Trace, Response> {
    let topology = q.get("topology").map(String::as_str).unwrap_or("");
    let skel = match topology.strip_prefix("client:") {
        // A skeleton posted to /api/v1/bvh (or opened with), while the server keeps its mapping.
        Some(hash) => s.snapshot().skeletons.get(hash).map(|r| r.client.clone()),
        None => s.index().skeletons.get(topology).cloned(),
    }
    .ok_or_else(|| {
        (
            StatusCode::NOT_FOUND,
            format!(
                "topology {topology:?} is not a skeleton kind of the database nor a client \
                 skeleton it knows (post the file to /api/v1/bvh again)\n"
            ),
        )
            .into_response()
    })?;
    let (mass, height) = (number(q, "mass")?, number(q, "height")?);
    let open = pb::Open {
        mass,
        height,
        ..Default::default()
    };
    let (mass, height) = convert::body(&open).map_err(|st| bad(st.message().to_string()))?;
    let frames = pb::ClipFrames::decode(body)
        .map_err(|e| bad(format!("body is not a recoil.v1.ClipFrames: {e}")))?;
    if !(frames.frame_time.is_finite() && frames.frame_time > 0.0 && frames.frame_time <= 1.0) {
        return Err(bad(format!(
            "frame_time {} must be in (0, 1] s",
            frames.frame_time
        )));
    }
    if frames.poses.len() > MAX_TRACE_POSES {
        return Err(bad(format!(
            "{} poses: at most {MAX_TRACE_POSES} per request",
            frames.poses.len()
        )));
    }
    let mut last = None;
    for p in &frames.poses {
        last = Some(
            convert::pose(p, skel.len(), last)
                .map_err(|st| bad(st.message().to_string()))?
                .time,
        );
    }
    let clip = client::to_clip(skel.clone(), frames.frame_time, &frames.poses);
    let body = BodyModel::new(&skel, mass, height);
    Ok(trace::trace(&body, &clip))
}
