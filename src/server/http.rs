//! The HTTP side: `/healthz` (live), `/readyz` (serving, and which snapshot), `/metrics`
//! (Prometheus), `POST /admin/reload` (the database file again, see [`super::snapshot`]), a small
//! JSON API mirroring the listing calls under `/api/v1`, the `Session` stream over a WebSocket
//! at `/api/v1/session` (see [`super::ws`]), and the viewer page at `/` with what it draws
//! (see [`super::web`] and [`super::plots`]), a capture of the caller's own skeleton included
//! (`POST /api/v1/bvh`, [`super::import`]).

use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use axum::extract::{DefaultBodyLimit, Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};

use super::{Shared, catalog, import, plots, web, ws};
use crate::labels::MotionType;

/// The HTTP routes; `with_admin` = also `/metrics` and `/admin/*` (false when
/// `server.admin_listen` serves them on an address of their own, [`admin_router`]).
pub fn router(shared: Arc<Shared>, with_admin: bool) -> Router {
    let r = Router::new()
        .route("/healthz", get(|| async { "ok\n" }))
        .route("/readyz", get(readyz));
    let r = if with_admin {
        r.merge(admin_routes())
    } else {
        r
    };
    r.route("/api/v1/skeletons", get(kinds))
        .route("/api/v1/skeletons/{topology}", get(skeleton))
        .route("/api/v1/clips", get(clips))
        .route("/api/v1/clips/{id}/frames", get(plots::frames))
        .route("/api/v1/trace", post(plots::trace))
        .route(
            "/api/v1/bvh",
            post(import::import).layer(DefaultBodyLimit::max(import::MAX_BVH_BYTES)),
        )
        .route("/api/v1/session", get(ws::upgrade))
        .merge(web::router())
        .with_state(shared)
}

/// Unknown paths on the shared port: gRPC's UNIMPLEMENTED for gRPC calls (what tonic's own
/// fallback answers), a plain 404 for HTTP (tonic's answers 200 with a gRPC status, which made
/// `/metrics` look served on the main port when `server.admin_listen` had moved it).
pub(crate) async fn not_found(req: axum::extract::Request) -> axum::response::Response {
    use axum::response::IntoResponse as _;
    let grpc = req
        .headers()
        .get(axum::http::header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes().starts_with(b"application/grpc"));
    if grpc {
        tonic::Status::unimplemented(format!("no method {}", req.uri().path())).into_http()
    } else {
        (axum::http::StatusCode::NOT_FOUND, "not found\n").into_response()
    }
}

/// `/metrics` and `/admin/*` alone, for `server.admin_listen`.
pub fn admin_router(shared: Arc<Shared>) -> Router {
    admin_routes().with_state(shared)
}

fn admin_routes() -> Router<Arc<Shared>> {
    Router::new()
        .route("/metrics", get(metrics))
        .route("/admin/reload", post(reload))
}

/// 200 "ready" while serving; 503 "draining" from the moment shutdown starts. The second line
/// names the database snapshot served.
async fn readyz(State(s): State<Arc<Shared>>) -> Response {
    let snap = format!("snapshot sha256:{}\n", s.snapshot().sha256);
    if s.ready.load(Ordering::Acquire) && !*s.shutdown.borrow() {
        (StatusCode::OK, format!("ready\n{snap}")).into_response()
    } else {
        (StatusCode::SERVICE_UNAVAILABLE, format!("draining\n{snap}")).into_response()
    }
}

/// What `POST /admin/reload` did: the database (see [`super::snapshot`]), and the TLS
/// certificate and the tokens file when those are configured.
#[derive(serde::Serialize)]
struct ReloadReport {
    #[serde(flatten)]
    database: super::snapshot::Reloaded,
    /// True when a TLS certificate was read again.
    tls: bool,
    /// Tokens accepted after the reload (absent without authentication).
    #[serde(skip_serializing_if = "Option::is_none")]
    tokens: Option<usize>,
}

/// `POST /admin/reload`: reads the TLS certificate (and client CA), the tokens file and
/// `data.database` again, as SIGHUP does; each part that loads is swapped in. 422 with every
/// refused part's reason when any is refused (the old one of that part goes on).
async fn reload(State(s): State<Arc<Shared>>) -> Response {
    let mut refused = Vec::new();
    let tls = s.reload_tls().unwrap_or_else(|e| {
        refused.push(format!("TLS: {e:#}"));
        false
    });
    let tokens = s.reload_tokens().unwrap_or_else(|e| {
        refused.push(format!("tokens: {e:#}"));
        None
    });
    let database = super::snapshot::reload(&s)
        .await
        .map_err(|e| refused.push(format!("{e:#}")));
    match database {
        Ok(database) if refused.is_empty() => Json(ReloadReport {
            database,
            tls,
            tokens,
        })
        .into_response(),
        _ => (StatusCode::UNPROCESSABLE_ENTITY, refused.join("\n") + "\n").into_response(),
    }
}

async fn metrics(State(s): State<Arc<Shared>>) -> Response {
    (
        [(header::CONTENT_TYPE, "text/plain; version=0.0.4")],
        s.metrics.render(),
    )
        .into_response()
}

async fn kinds(State(s): State<Arc<Shared>>) -> Json<Vec<catalog::KindInfo>> {
    Json(catalog::kinds(&s.index()))
}

async fn skeleton(State(s): State<Arc<Shared>>, Path(t): Path<String>) -> Response {
    match catalog::skeleton(&s.index(), &t) {
        Some(k) => Json(k).into_response(),
        None => (StatusCode::NOT_FOUND, format!("no skeleton kind {t:?}\n")).into_response(),
    }
}

async fn clips(State(s): State<Arc<Shared>>, Query(q): Query<HashMap<String, String>>) -> Response {
    let motion = match q.get("motion").map(|m| MotionType::parse(m).ok_or(m)) {
        None => None,
        Some(Ok(m)) => Some(m),
        Some(Err(m)) => {
            return (
                StatusCode::BAD_REQUEST,
                format!("motion {m:?} is not walk, run or jump\n"),
            )
                .into_response();
        }
    };
    let topology = q
        .get("topology")
        .map(String::as_str)
        .filter(|t| !t.is_empty());
    Json(catalog::clips(&s.index(), topology, motion)).into_response()
}
