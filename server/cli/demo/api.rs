//! Requests into the server's own router: the demo goes through exactly the handlers a user's
//! client reaches, without a network hop.

use axum::body::Body;
use axum::http::Request;
use http_body_util::BodyExt;
use tower::ServiceExt;

use crate::api::{self, AppState};
use crate::cli::CliError;

/// Sends `req`; returns the status and the body as JSON (`Null` when it is not JSON).
pub async fn call(state: &AppState, req: Request<Body>) -> Result<(u16, serde_json::Value), CliError> {
    let response = api::app(state.clone()).oneshot(req).await.map_err(|e| CliError::Failed(e.to_string()))?;
    let status = response.status().as_u16();
    let body = response.into_body().collect().await.map_err(|e| CliError::Failed(e.to_string()))?.to_bytes();
    Ok((status, serde_json::from_slice(&body).unwrap_or(serde_json::Value::Null)))
}

/// `GET uri`.
pub async fn get(state: &AppState, uri: &str) -> Result<(u16, serde_json::Value), CliError> {
    call(state, Request::get(uri).body(Body::empty()).map_err(|e| CliError::Failed(e.to_string()))?).await
}

/// A JSON request.
pub async fn send_json(state: &AppState, method: &str, uri: &str, body: serde_json::Value) -> Result<(u16, serde_json::Value), CliError> {
    let req = Request::builder()
        .method(method)
        .uri(uri)
        .header("content-type", "application/json")
        .body(Body::from(body.to_string()))
        .map_err(|e| CliError::Failed(e.to_string()))?;
    call(state, req).await
}

/// A request with a raw body.
pub async fn send_bytes(state: &AppState, uri: &str, content_type: &str, body: Vec<u8>) -> Result<(u16, serde_json::Value), CliError> {
    let req = Request::post(uri).header("content-type", content_type).body(Body::from(body)).map_err(|e| CliError::Failed(e.to_string()))?;
    call(state, req).await
}

/// Fails with `what` and the server's answer unless the status is `expected`.
pub fn expect(status: u16, expected: u16, what: &str, body: &serde_json::Value) -> Result<(), CliError> {
    if status == expected {
        return Ok(());
    }
    let detail = body["detail"].as_str().map(str::to_string).unwrap_or_else(|| body.to_string());
    Err(CliError::Failed(format!("{what} failed ({status}): {detail}")))
}
