//! The browser viewer: every file of `web/`, embedded in the binary by `build.rs` so the server needs
//! no files beside it and the page fetches nothing from a CDN. Plain ES modules, no build step.

use axum::extract::Path;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

include!(concat!(env!("OUT_DIR"), "/web_files.rs"));

fn content_type(path: &str) -> &'static str {
    match path.rsplit_once('.').map(|(_, ext)| ext) {
        Some("html") => "text/html; charset=utf-8",
        Some("js" | "mjs") => "text/javascript; charset=utf-8",
        Some("css") => "text/css; charset=utf-8",
        Some("json") => "application/json",
        Some("svg") => "image/svg+xml",
        Some("png") => "image/png",
        Some("wasm") => "application/wasm",
        _ => "application/octet-stream",
    }
}

/// `SITETWIN_WEB_DIR`: serve the viewer from this directory instead of the embedded copy, so
/// front-end work needs no rebuild (read once, at the first request).
fn web_dir() -> Option<&'static std::path::Path> {
    static DIR: std::sync::OnceLock<Option<std::path::PathBuf>> = std::sync::OnceLock::new();
    DIR.get_or_init(|| std::env::var_os("SITETWIN_WEB_DIR").map(std::path::PathBuf::from)).as_deref()
}

fn serve(path: &str) -> Response {
    if let Some(dir) = web_dir() {
        return match std::fs::read(dir.join(path)) {
            Ok(bytes) => ([(header::CONTENT_TYPE, content_type(path)), (header::CACHE_CONTROL, "no-cache")], bytes).into_response(),
            Err(_) => super::error::ApiError::not_found("no such file of the viewer").into_response(),
        };
    }
    match WEB_FILES.iter().find(|(p, _)| *p == path) {
        // no-cache: the browser revalidates, so a new server binary never runs with a stale module.
        Some((_, bytes)) => (
            [(header::CONTENT_TYPE, HeaderValue::from_static(content_type(path))), (header::CACHE_CONTROL, HeaderValue::from_static("no-cache"))],
            *bytes,
        )
            .into_response(),
        None => super::error::ApiError::not_found("no such file of the viewer").into_response(),
    }
}

pub(super) async fn index() -> Response {
    serve("index.html")
}

pub(super) async fn file(Path(path): Path<String>) -> Response {
    if path.split('/').any(|part| part.is_empty() || part == "." || part == "..") {
        return StatusCode::NOT_FOUND.into_response();
    }
    serve(&path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_page_and_its_modules_are_embedded() {
        assert!(WEB_FILES.iter().any(|(p, _)| *p == "index.html"));
        for (p, _) in WEB_FILES {
            assert!(!p.contains("node_modules"), "{p}");
        }
    }

    #[test]
    fn types_follow_the_extension() {
        assert_eq!(content_type("viewer/points.js"), "text/javascript; charset=utf-8");
        assert_eq!(content_type("index.html"), "text/html; charset=utf-8");
        assert_eq!(content_type("blob"), "application/octet-stream");
    }
}
