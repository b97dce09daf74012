//! Bearer tokens and roles, on SQLite and PostgreSQL.

mod common;

use axum::body::Body;
use axum::http::Request;
use common::{Backend, TestApp};
use serde_json::json;
use sitetwin::storage::tokens::{self, Role};

fn with_token(method: &str, uri: &str, token: Option<&str>, body: Option<serde_json::Value>) -> Request<Body> {
    let mut b = Request::builder().method(method).uri(uri);
    if let Some(t) = token {
        b = b.header("authorization", format!("Bearer {t}"));
    }
    match body {
        Some(v) => b.header("content-type", "application/json").body(Body::from(v.to_string())).unwrap(),
        None => b.body(Body::empty()).unwrap(),
    }
}

async fn roles(backend: Backend) {
    let Some(app) = TestApp::start_with(backend, |c| c.no_auth = false).await else { return };
    let db = &app.state.db;
    let (_, viewer) = tokens::create(db, Role::Viewer, Some("wall screen")).await.unwrap();
    let (_, ingest) = tokens::create(db, Role::Ingest, None).await.unwrap();
    let (_, admin) = tokens::create(db, Role::Admin, None).await.unwrap();

    let (s, p) = app.json(with_token("GET", "/api/v1/sites", None, None)).await;
    assert_eq!(s, 401, "{p}");
    let (s, h, _) = app.send(with_token("GET", "/api/v1/sites", None, None)).await;
    assert_eq!((s.as_u16(), h.get("www-authenticate").map(|v| v.to_str().unwrap().to_string())), (401, Some("Bearer".into())));
    let (s, _) = app.json(with_token("GET", "/api/v1/sites", Some("stk_not_a_real_token"), None)).await;
    assert_eq!(s, 401);
    let (s, _) = app
        .json(Request::get("/api/v1/sites").header("authorization", "Basic dXNlcjpwYXNz").body(Body::empty()).unwrap())
        .await;
    assert_eq!(s, 401);

    // Reads need viewer, writes ingest.
    let (s, _) = app.json(with_token("GET", "/api/v1/sites", Some(&viewer), None)).await;
    assert_eq!(s, 200);
    let (s, p) = app.json(with_token("POST", "/api/v1/sites", Some(&viewer), Some(json!({"name": "A"})))).await;
    assert_eq!(s, 403, "{p}");
    assert!(p["detail"].as_str().unwrap().contains("ingest"));
    let (s, _) = app.json(with_token("POST", "/api/v1/sites", Some(&ingest), Some(json!({"name": "A"})))).await;
    assert_eq!(s, 201);
    let (s, _) = app.json(with_token("POST", "/api/v1/sites", Some(&admin), Some(json!({"name": "B"})))).await;
    assert_eq!(s, 201);

    // Token management is admin only.
    let (s, _) = app.json(with_token("GET", "/api/v1/tokens", Some(&ingest), None)).await;
    assert_eq!(s, 403);
    let (s, list) = app.json(with_token("GET", "/api/v1/tokens", Some(&admin), None)).await;
    assert_eq!(s, 200);
    assert_eq!(list.as_array().unwrap().len(), 3);
    assert!(list.to_string().find("stk_").is_none(), "secrets are never listed");
    let (s, created) = app.json(with_token("POST", "/api/v1/tokens", Some(&admin), Some(json!({"role": "viewer"})))).await;
    assert_eq!(s, 201);
    let secret = created["secret"].as_str().unwrap().to_string();
    let (s, _) = app.json(with_token("GET", "/api/v1/sites", Some(&secret), None)).await;
    assert_eq!(s, 200);
    let (s, _) = app.json(with_token("POST", "/api/v1/tokens", Some(&admin), Some(json!({"role": "root"})))).await;
    assert_eq!(s, 422);

    // Revoked tokens stop working at once.
    let id = created["id"].as_str().unwrap();
    let (s, _) = app.json(with_token("DELETE", &format!("/api/v1/tokens/{id}"), Some(&admin), None)).await;
    assert_eq!(s, 204);
    let (s, _) = app.json(with_token("GET", "/api/v1/sites", Some(&secret), None)).await;
    assert_eq!(s, 401);
    let (s, _) = app.json(with_token("DELETE", "/api/v1/tokens/tok_nope", Some(&admin), None)).await;
    assert_eq!(s, 404);

    // The query-parameter form is for websocket upgrades only, so tokens stay out of ordinary URLs.
    let (s, _) = app.json(with_token("GET", &format!("/api/v1/sites?access_token={viewer}"), None, None)).await;
    assert_eq!(s, 401);

    // Health and metrics stay open for probes.
    let (s, h) = app.json(with_token("GET", "/healthz", None, None)).await;
    assert_eq!((s.as_u16(), h["status"].as_str()), (200, Some("ok")));
    app.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn roles_sqlite() {
    roles(Backend::Sqlite).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn roles_postgres() {
    roles(Backend::Postgres).await;
}
