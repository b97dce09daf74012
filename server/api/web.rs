//! The browser viewer: every file of `web/`, embedded in the binary by `build.rs` so the server needs
//! no files beside it and the page fetches nothing from a CDN. Plain ES modules, no build step.

use std::borrow::Cow;

use axum::extract::Path;
use axum::http::header;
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

/// The file at `path` (relative to `web/`), from `SITETWIN_WEB_DIR` or the embedded copy.
async fn serve(path: &str) -> Response {
    let bytes: Option<Cow<'static, [u8]>> = match web_dir() {
        Some(dir) => tokio::fs::read(dir.join(path)).await.ok().map(Cow::Owned),
        None => WEB_FILES.iter().find(|(p, _)| *p == path).map(|(_, b)| Cow::Borrowed(*b)),
    };
    match bytes {
        // no-cache: the browser revalidates, so a new server binary never runs with a stale module.
        Some(bytes) => ([(header::CONTENT_TYPE, content_type(path)), (header::CACHE_CONTROL, "no-cache")], bytes).into_response(),
        None => not_found(),
    }
}

fn not_found() -> Response {
    super::error::ApiError::not_found("no such file of the viewer").into_response()
}

pub(super) async fn index() -> Response {
    serve("index.html").await
}

pub(super) async fn file(Path(path): Path<String>) -> Response {
    if path.split('/').any(|part| part.is_empty() || part == "." || part == "..") {
        return not_found();
    }
    serve(&path).await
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
