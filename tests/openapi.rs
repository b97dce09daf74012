//! The OpenAPI document is generated from the handlers; check that it lists every route the router
//! serves and that every documented operation is really routed.

mod common;

use common::{Backend, TestApp, request};

/// Every (method, path) the server is meant to serve. Adding a route means adding it here, which
/// makes this test catch a route that was wired without documentation (or the reverse).
const EXPECTED: &[(&str, &str)] = &[
    ("get", "/healthz"),
    ("get", "/metrics"),
    ("get", "/api/v1/sites"),
    ("post", "/api/v1/sites"),
    ("get", "/api/v1/sites/{id}"),
    ("patch", "/api/v1/sites/{id}"),
    ("delete", "/api/v1/sites/{id}"),
    ("get", "/api/v1/sites/{id}/clouds"),
    ("post", "/api/v1/sites/{id}/clouds"),
    ("get", "/api/v1/sites/{id}/clouds/{cid}"),
    ("delete", "/api/v1/sites/{id}/clouds/{cid}"),
    ("get", "/api/v1/sites/{id}/clouds/{cid}/data"),
    ("get", "/api/v1/sites/{id}/cameras"),
    ("post", "/api/v1/sites/{id}/cameras"),
    ("post", "/api/v1/sites/{id}/cameras/refine"),
    ("get", "/api/v1/cameras/{cid}"),
    ("put", "/api/v1/cameras/{cid}"),
    ("delete", "/api/v1/cameras/{cid}"),
    ("get", "/api/v1/cameras/{cid}/view"),
    ("get", "/api/v1/sites/{id}/live"),
    ("post", "/api/v1/cameras/{cid}/detections"),
    ("get", "/api/v1/cameras/{cid}/ingest"),
    ("post", "/api/v1/cameras/{cid}/frames"),
    ("get", "/api/v1/cameras/{cid}/video"),
    ("get", "/api/v1/detector"),
    ("get", "/api/v1/sites/{id}/pipeline"),
    ("get", "/api/v1/sites/{id}/registrations"),
    ("post", "/api/v1/sites/{id}/registrations"),
    ("get", "/api/v1/sites/{id}/map"),
    ("post", "/api/v1/sites/{id}/map"),
    ("get", "/api/v1/sites/{id}/map/builds/{bid}"),
    ("get", "/api/v1/sites/{id}/map/versions"),
    ("get", "/api/v1/sites/{id}/map/lod"),
    ("get", "/api/v1/sites/{id}/map/lod/{level}"),
    ("get", "/api/v1/registrations/{rid}"),
    ("delete", "/api/v1/registrations/{rid}"),
    ("get", "/api/v1/registrations/{rid}/events"),
    ("get", "/api/v1/tokens"),
    ("post", "/api/v1/tokens"),
    ("delete", "/api/v1/tokens/{tid}"),
    ("get", "/api/v1/sites/{id}/objects"),
    ("get", "/api/v1/objects/{oid}"),
    ("get", "/api/v1/objects/{oid}/trajectory"),
];

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn document_matches_router() {
    let app = TestApp::start(Backend::Sqlite).await.unwrap();
    let (s, doc) = app.json(request("GET", "/api/v1/openapi.json")).await;
    assert_eq!(s, 200);
    assert!(doc["openapi"].as_str().unwrap().starts_with("3."));
    let mut documented = vec![];
    for (path, item) in doc["paths"].as_object().unwrap() {
        for method in item.as_object().unwrap().keys() {
            if ["get", "post", "put", "patch", "delete"].contains(&method.as_str()) {
                documented.push((method.clone(), path.clone()));
            }
        }
    }
    documented.sort();
    let mut expected: Vec<(String, String)> = EXPECTED.iter().map(|(m, p)| (m.to_string(), p.to_string())).collect();
    expected.sort();
    assert_eq!(documented, expected);

    // Each documented operation reaches a handler: never the router's 404 or 405 fallback.
    for (method, path) in &documented {
        let uri = path.replace("{id}", "site_x").replace("{cid}", "cld_x").replace("{tid}", "tok_x").replace("{oid}", "obj_x").replace("{rid}", "reg_x").replace("{bid}", "map_x").replace("{level}", "0");
        let req = axum::http::Request::builder().method(method.to_uppercase().as_str()).uri(&uri).body(axum::body::Body::empty()).unwrap();
        let (s, _, body) = app.send(req).await;
        let text = String::from_utf8_lossy(&body);
        assert!(s != 405 && !text.contains("no such endpoint"), "{method} {uri} is documented but not routed ({s}: {text})");
    }
    // Every operation that answers errors documents the problem schema.
    assert!(doc["components"]["schemas"]["Problem"].is_object());
    // History positions say whether they were smoothed; the pipeline status counts the revisions.
    assert_eq!(doc["components"]["schemas"]["PositionJson"]["properties"]["smoothed"]["type"], "boolean", "{}", doc["components"]["schemas"]["PositionJson"]);
    assert!(doc["components"]["schemas"]["RunnerStatus"]["properties"]["smoothed_steps"].is_object());
    assert!(doc["components"]["securitySchemes"]["bearer"].is_object());
    app.finish().await;
}
