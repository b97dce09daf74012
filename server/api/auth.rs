//! Bearer-token authentication as extractors.
//!
//! A handler states the weakest role it accepts in its signature (`Authorized<Ingest>`); the extractor
//! runs before the body is read, so an unauthorised upload is refused without receiving it. A missing
//! token is told apart from an unknown one (both 401) and from a valid but too weak one (403).
//! Websocket upgrades may carry the token as `?access_token=` because browsers cannot set headers
//! there; other requests must use the `Authorization` header so tokens stay out of URLs and logs.

use std::marker::PhantomData;

use axum::extract::FromRequestParts;
use axum::http::header;
use axum::http::request::Parts;

use super::AppState;
use super::error::ApiError;
use crate::storage::tokens::{self, Role};

/// Who is calling.
#[derive(Debug, Clone)]
pub struct Caller {
    /// The token's id (`None` when authentication is off).
    pub token_id: Option<String>,
    /// The caller's role.
    pub role: Role,
}

/// The weakest role a handler accepts.
pub trait MinRole {
    /// That role.
    const ROLE: Role;
}

/// Read access.
pub struct Viewer;
/// Write access to data.
pub struct Ingest;
/// Administration.
pub struct Admin;
impl MinRole for Viewer {
    const ROLE: Role = Role::Viewer;
}
impl MinRole for Ingest {
    const ROLE: Role = Role::Ingest;
}
impl MinRole for Admin {
    const ROLE: Role = Role::Admin;
}

/// A caller holding at least role `R`.
pub struct Authorized<R>(pub Caller, PhantomData<R>);

fn bearer_token(parts: &Parts) -> Result<Option<String>, ApiError> {
    if let Some(value) = parts.headers.get(header::AUTHORIZATION) {
        let text = value.to_str().map_err(|_| ApiError::unauthorized("the Authorization header is not text"))?;
        let Some(token) = text.strip_prefix("Bearer ").or_else(|| text.strip_prefix("bearer ")) else {
            return Err(ApiError::unauthorized("use `Authorization: Bearer <token>`"));
        };
        return Ok(Some(token.trim().to_string()));
    }
    let is_websocket = parts
        .headers
        .get(header::UPGRADE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.eq_ignore_ascii_case("websocket"));
    if is_websocket {
        if let Some(q) = parts.uri.query() {
            for pair in q.split('&') {
                if let Some(v) = pair.strip_prefix("access_token=") {
                    return Ok(Some(v.to_string()));
                }
            }
        }
    }
    Ok(None)
}

impl<R: MinRole> FromRequestParts<AppState> for Authorized<R> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, ApiError> {
        if state.config.no_auth {
            return Ok(Authorized(Caller { token_id: None, role: Role::Admin }, PhantomData));
        }
        let Some(secret) = bearer_token(parts)? else {
            return Err(ApiError::unauthorized("this endpoint needs a token: send `Authorization: Bearer <token>` (create one with `sitetwin token create --role viewer`)"));
        };
        let Some(token) = tokens::authenticate(&state.db, &secret).await? else {
            return Err(ApiError::unauthorized("the token is unknown or revoked"));
        };
        if token.role < R::ROLE {
            return Err(ApiError::forbidden(format!(
                "this needs the {} role; the token has {}",
                R::ROLE.as_str(),
                token.role.as_str()
            )));
        }
        Ok(Authorized(Caller { token_id: Some(token.id), role: token.role }, PhantomData))
    }
}
