//! Sites over HTTP, on SQLite and PostgreSQL.

mod common;

use common::{TestApp, json_request, request};
use serde_json::json;

async fn crud(app: &TestApp) {
    let (s, site) = app
        .json(json_request("POST", "/api/v1/sites", json!({"name": "North tower", "origin": {"lat": 37.459, "lon": 126.952, "h": 45.0}})))
        .await;
    assert_eq!(s, 201, "{site}");
    let id = site["id"].as_str().unwrap().to_string();
    assert_eq!(site["name"], "North tower");
    assert_eq!(site["origin"]["lat"], 37.459);
    assert_eq!(site["origin"]["h"], 45.0);

    let (s, no_origin) = app.json(json_request("POST", "/api/v1/sites", json!({"name": "Depot"}))).await;
    assert_eq!(s, 201);
    assert!(no_origin["origin"].is_null());

    let (s, list) = app.json(request("GET", "/api/v1/sites")).await;
    assert_eq!(s, 200);
    assert_eq!(list.as_array().unwrap().len(), 2);

    let (s, got) = app.json(request("GET", &format!("/api/v1/sites/{id}"))).await;
    assert_eq!((s, &got["name"]), (axum::http::StatusCode::OK, &json!("North tower")));

    // PATCH changes only what is present; null clears the origin.
    let (s, patched) = app.json(json_request("PATCH", &format!("/api/v1/sites/{id}"), json!({"name": "North tower A"}))).await;
    assert_eq!(s, 200);
    assert_eq!(patched["name"], "North tower A");
    assert_eq!(patched["origin"]["lon"], 126.952);
    let (_, cleared) = app.json(json_request("PATCH", &format!("/api/v1/sites/{id}"), json!({"origin": null}))).await;
    assert!(cleared["origin"].is_null());
    assert_eq!(cleared["name"], "North tower A");

    // Names are unique.
    let (s, p) = app.json(json_request("POST", "/api/v1/sites", json!({"name": "Depot"}))).await;
    assert_eq!(s, 409, "{p}");
    let (s, _) = app.json(json_request("PATCH", &format!("/api/v1/sites/{id}"), json!({"name": "Depot"}))).await;
    assert_eq!(s, 409);

    let (s, _) = app.json(request("DELETE", &format!("/api/v1/sites/{id}"))).await;
    assert_eq!(s, 204);
    let (s, p) = app.json(request("GET", &format!("/api/v1/sites/{id}"))).await;
    assert_eq!(s, 404);
    assert!(p["detail"].as_str().unwrap().contains(&id));
    let (s, _) = app.json(request("DELETE", &format!("/api/v1/sites/{id}"))).await;
    assert_eq!(s, 404);
}
on_both_backends!(site_crud, crud);

async fn bad_input(app: &TestApp) {
    let cases = [
        (json!({"name": ""}), 422),
        (json!({"name": "   "}), 422),
        (json!({"name": "x".repeat(201)}), 422),
        (json!({"name": "a\u{7}b"}), 422),
        (json!({"name": "ok", "origin": {"lat": 91.0, "lon": 0.0, "h": 0.0}}), 422),
        (json!({"name": "ok", "origin": {"lat": 10.0, "lon": -181.0, "h": 0.0}}), 422),
        (json!({"name": "ok", "origin": {"lat": 10.0, "lon": 10.0, "h": 1e9}}), 422),
        (json!({"name": "ok", "origin": {"lat": "north"}}), 422),
        (json!({"name": "ok", "colour": "red"}), 422),
        (json!({}), 422),
        (json!([1, 2]), 422),
    ];
    for (body, want) in cases {
        let (s, p) = app.json(json_request("POST", "/api/v1/sites", body.clone())).await;
        assert_eq!(s.as_u16(), want, "{body} → {p}");
    }
    // Not JSON at all, JSON without the content type, an oversized body.
    let (s, _, _) = app
        .send(axum::http::Request::post("/api/v1/sites").header("content-type", "application/json").body("{nope".into()).unwrap())
        .await;
    assert_eq!(s, 400);
    let (s, _, _) = app.send(axum::http::Request::post("/api/v1/sites").body(r#"{"name":"x"}"#.into()).unwrap()).await;
    assert_eq!(s, 415);
    let huge = format!(r#"{{"name":"{}"}}"#, "y".repeat(2 << 20));
    let (s, _, _) = app
        .send(axum::http::Request::post("/api/v1/sites").header("content-type", "application/json").body(huge.into()).unwrap())
        .await;
    assert_eq!(s, 413);
    let (s, _) = app.json(request("GET", "/api/v1/nowhere")).await;
    assert_eq!(s, 404);
    let (s, _) = app.json(request("PUT", "/api/v1/sites")).await;
    assert_eq!(s, 405);
    // Nothing was created by any of it.
    let (_, list) = app.json(request("GET", "/api/v1/sites")).await;
    assert_eq!(list, json!([]));
}
on_both_backends!(site_bad_input, bad_input);
