//! The viewer page at `/` and `/viewer`, with its scripts and three.js, embedded in the binary.
//!
//! The files live in `web/` of the repository (three.js 0.187.0 from its npm package, vendored
//! under `web/vendor/three/`, the whole `build/` folder plus the orbit controls) and are compiled
//! in with `include_bytes!`, so `recoil serve` is one file that needs no network, no CDN and no
//! folder beside it. The page maps the bare specifier `three` to `/vendor/three/build/
//! three.module.js` with an import map.

use axum::Router;
use axum::extract::Path;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;

macro_rules! asset {
    ($path:literal) => {
        (
            $path,
            include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/web/", $path)) as &[u8],
        )
    };
}

/// Every file the page loads, by its path under `web/`.
static ASSETS: &[(&str, &[u8])] = &[
    asset!("index.html"),
    asset!("style.css"),
    asset!("js/app.js"),
    asset!("js/proto.js"),
    asset!("js/push.js"),
    asset!("js/timing.js"),
    asset!("js/scene.js"),
    asset!("js/plots.js"),
    asset!("js/session.js"),
    asset!("js/socket-worker.js"),
    asset!("vendor/three/LICENSE"),
    asset!("vendor/three/build/three.module.js"),
    asset!("vendor/three/build/three.core.js"),
    asset!("vendor/three/build/three.cjs"),
    asset!("vendor/three/build/three.tsl.js"),
    asset!("vendor/three/build/three.webgpu.js"),
    asset!("vendor/three/build/three.webgpu.nodes.js"),
    asset!("vendor/three/examples/jsm/controls/OrbitControls.js"),
];

/// The page's routes: `/`, `/viewer`, `/web/{path}` and an empty `/favicon.ico`.
pub fn router<S: Clone + Send + Sync + 'static>() -> Router<S> {
    Router::new()
        .route("/", get(page))
        .route("/viewer", get(page))
        .route("/web/{*path}", get(file))
        // Browsers ask for it on their own; the page has none.
        .route("/favicon.ico", get(|| async { StatusCode::NO_CONTENT }))
}

async fn page() -> Response {
    serve("index.html")
}

async fn file(Path(path): Path<String>) -> Response {
    serve(&path)
}

/// One embedded file with its content type, or 404.
fn serve(path: &str) -> Response {
    match ASSETS.iter().find(|(p, _)| *p == path) {
        Some((p, bytes)) => (
            [
                (header::CONTENT_TYPE, content_type(p)),
                (header::CACHE_CONTROL, "no-cache"),
            ],
            *bytes,
        )
            .into_response(),
        None => (StatusCode::NOT_FOUND, format!("no file {path:?}\n")).into_response(),
    }
}

fn content_type(path: &str) -> &'static str {
    match path.rsplit_once('.').map(|(_, e)| e) {
        Some("html") => "text/html; charset=utf-8",
        Some("css") => "text/css; charset=utf-8",
        Some("js") => "text/javascript; charset=utf-8",
        _ => "text/plain; charset=utf-8",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_script_the_page_imports_is_embedded() {
        let html = std::str::from_utf8(ASSETS[0].1).unwrap();
        assert!(html.contains("\"three\": \"/web/vendor/three/build/three.module.js\""));
        for (path, bytes) in ASSETS.iter().filter(|(p, _)| p.starts_with("js/")) {
            let text = std::str::from_utf8(bytes).unwrap();
            // Module imports, and scripts started as workers (`new URL('./x.js', import.meta.url)`).
            let imports = text
                .lines()
                .filter(|l| l.starts_with("import "))
                .filter_map(|l| l.split(['\'', '"']).nth(1));
            let workers = text
                .split("new URL(")
                .skip(1)
                .filter_map(|rest| rest.split(['\'', '"']).nth(1));
            for spec in imports.chain(workers) {
                if let Some(local) = spec.strip_prefix("./") {
                    let want = format!("js/{local}");
                    assert!(
                        ASSETS.iter().any(|(p, _)| *p == want),
                        "{path} imports {spec}, which is not embedded"
                    );
                }
            }
        }
    }
}
