//! `POST /api/v1/bvh`: a capture of the caller's own skeleton, read as the server reads its
//! database files (any joint naming, up axis and unit: detected), mapped onto the database
//! (the mapping `ResolveSkeleton` gives) and answered as JSON the viewer can draw and stream
//! back: the skeleton in metres and Y-up (the `Open.skeleton` a session opens with), its exertion
//! joints, the mapping, and its poses at up to 60 per second.
//!
//! A file that does not read is answered 422 with the reader's line and reason; a skeleton the
//! server cannot map, 422 with the mapping's reason.

use std::collections::HashMap;
use std::sync::Arc;

use axum::body::Bytes;
use axum::extract::{Query, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::Serialize;

use super::catalog::JointInfo;
use super::{Shared, client};
use crate::labels::Exertion;
use crate::mocap::{Clip, LoadOptions, bvh};

/// Most bytes a posted file may have (plain text; gzip-compressed files inflate up to the
/// reader's own bound).
pub const MAX_BVH_BYTES: usize = 32 << 20;
/// Frames per second the poses are thinned to, at most.
const MAX_RATE: f64 = 60.0;

/// The answer: what the page needs to draw the capture and open a session on its skeleton.
#[derive(Debug, Serialize)]
pub struct Imported {
    pub name: String,
    /// The skeleton as opened with: `topology` is `client:` and the skeleton's hash (what
    /// `/api/v1/trace?topology=` takes for it).
    pub skeleton: ClientSkeletonInfo,
    pub mapping: MappingInfo,
    /// Scale applied to reach metres (1 = the file was in metres).
    pub scale: f32,
    /// Frames in the file, and the seconds between the poses answered.
    pub frames_in_file: usize,
    pub frame_time: f64,
    pub poses: Vec<PoseJson>,
}

#[derive(Debug, Serialize)]
pub struct ClientSkeletonInfo {
    pub topology: String,
    pub joints: Vec<JointInfo>,
    /// Local rotations (x, y, z, w) of a standing reference pose, one per joint; empty when the
    /// rest pose stands.
    pub reference: Vec<[f32; 4]>,
    /// Each exertion point's joint on this skeleton (paired with the database kind's).
    pub exertion_joints: Vec<(Exertion, String)>,
}

#[derive(Debug, Serialize)]
pub struct MappingInfo {
    pub topology: String,
    pub coverage: f32,
    pub confidence: f32,
    pub warnings: Vec<String>,
}

/// A pose in the shape the page's protobuf decoder gives (`recoil.v1.Pose`).
#[derive(Debug, Serialize)]
pub struct PoseJson {
    pub time: f64,
    pub root: Xyz,
    pub rotations: Vec<Xyzw>,
}

#[derive(Debug, Serialize)]
pub struct Xyz {
    pub x: f32,
    pub y: f32,
    pub z: f32,
}

#[derive(Debug, Serialize)]
pub struct Xyzw {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    pub w: f32,
}

fn unprocessable(reason: String) -> Response {
    (StatusCode::UNPROCESSABLE_ENTITY, format!("{reason}\n")).into_response()
}

/// `POST /api/v1/bvh[?name=N]`, body the BVH file (plain or gzip).
pub async fn import(
    State(s): State<Arc<Shared>>,
    Query(q): Query<HashMap<String, String>>,
    body: Bytes,
) -> Response {
    let name = q
        .get("name")
        .cloned()
        .unwrap_or_else(|| "posted.bvh".into());
    // Reading, unit and axis detection and the role solve: off the reactor.
    super::plots::json_off_reactor("import", move || imported(&s, name, &body)).await
}

fn imported(s: &Shared, name: String, body: &[u8]) -> Result<Imported, Response> {
    if body.is_empty() {
        return Err(unprocessable(format!(
            "{name}: the body is empty (post the BVH file)"
        )));
    }
    let mut clip =
        bvh::parse(body).map_err(|e| unprocessable(format!("{name}:{}: {}", e.line, e.kind)))?;
    if clip.frames() == 0 {
        return Err(unprocessable(format!("{name}: the file has no frames")));
    }
    let scale = clip.apply(&LoadOptions::default());
    let open = client::client_skeleton(&clip.skeleton);
    let snap = s.snapshot();
    let r = snap
        .skeletons
        .resolve(&open, &snap.index())
        .map_err(|st| unprocessable(format!("{name}: {}", st.message())))?;
    let kind = &r.retarget.target;
    let exertion_joints = Exertion::ALL
        .iter()
        .filter_map(|e| {
            let t = e.joint(kind)?;
            let j = r.retarget.source_of(t)?;
            Some((*e, clip.skeleton.names[j].clone()))
        })
        .collect();
    let m = &r.mapping;
    Ok(Imported {
        name,
        skeleton: ClientSkeletonInfo {
            topology: format!("client:{}", m.skeleton_hash),
            joints: open
                .joints
                .iter()
                .map(|j| {
                    let o = j.offset.unwrap_or_default();
                    JointInfo {
                        name: j.name.clone(),
                        parent: j.parent,
                        offset: [o.x, o.y, o.z],
                    }
                })
                .collect(),
            reference: open
                .reference
                .iter()
                .map(|q| [q.x, q.y, q.z, q.w])
                .collect(),
            exertion_joints,
        },
        mapping: MappingInfo {
            topology: m.topology.clone(),
            coverage: m.coverage,
            confidence: m.confidence,
            warnings: m.warnings.clone(),
        },
        scale,
        frames_in_file: clip.frames(),
        frame_time: clip.frame_time as f64 * step(&clip) as f64,
        poses: poses(&clip),
    })
}

/// Every how many frames a pose is answered: the file's rate thinned to at most 60 per second.
fn step(clip: &Clip) -> usize {
    ((1.0 / MAX_RATE) / clip.frame_time as f64).round().max(1.0) as usize
}

fn poses(clip: &Clip) -> Vec<PoseJson> {
    let (n, ft) = (step(clip), clip.frame_time as f64);
    (0..clip.frames())
        .step_by(n)
        .map(|f| {
            let r = clip.root_translation[f];
            PoseJson {
                time: f as f64 * ft,
                root: Xyz {
                    x: r.x,
                    y: r.y,
                    z: r.z,
                },
                rotations: clip
                    .frame_rotations(f)
                    .iter()
                    .map(|q| Xyzw {
                        x: q.x,
                        y: q.y,
                        z: q.z,
                        w: q.w,
                    })
                    .collect(),
            }
        })
        .collect()
}
