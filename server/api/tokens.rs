//! `/api/v1/tokens`: token management for admins (the CLI's `sitetwin token …` does the same locally).

use axum::extract::State;
use axum::http::StatusCode;
use axum::response::IntoResponse;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Admin, Authorized};
use super::error::{ApiError, Problem};
use super::extract::{ApiJson, ApiPath};
use crate::storage::tokens::{self, Role, TokenRow};
use crate::timestamps::rfc3339;

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(create_token, list_tokens)).routes(routes!(revoke_token))
}

/// A token's record (never its secret).
#[derive(Debug, Serialize, ToSchema)]
pub struct Token {
    /// Opaque id, used to revoke it.
    pub id: String,
    /// Optional label.
    pub name: Option<String>,
    /// `viewer`, `ingest` or `admin`.
    pub role: &'static str,
    /// Creation time.
    pub created_at: String,
    /// Revocation time, once revoked.
    pub revoked_at: Option<String>,
}

impl From<TokenRow> for Token {
    fn from(t: TokenRow) -> Self {
        Token { id: t.id, name: t.name, role: t.role.as_str(), created_at: rfc3339(t.created_us), revoked_at: t.revoked_us.map(rfc3339) }
    }
}

/// A new token, with its secret shown this once.
#[derive(Debug, Serialize, ToSchema)]
pub struct NewToken {
    /// The record.
    #[serde(flatten)]
    pub token: Token,
    /// The bearer secret: store it now, it cannot be shown again.
    pub secret: String,
}

/// Body of `POST /api/v1/tokens`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateToken {
    /// `viewer`, `ingest` or `admin`.
    pub role: String,
    /// Optional label.
    #[serde(default)]
    pub name: Option<String>,
}

/// Create a token.
#[utoipa::path(post, path = "/api/v1/tokens", tag = "tokens", request_body = CreateToken,
    responses((status = 201, body = NewToken), (status = 403, body = Problem), (status = 422, body = Problem)))]
async fn create_token(
    _auth: Authorized<Admin>,
    State(state): State<AppState>,
    ApiJson(body): ApiJson<CreateToken>,
) -> Result<impl IntoResponse, ApiError> {
    let role = Role::parse(&body.role)
        .ok_or_else(|| ApiError::unprocessable(format!("role must be viewer, ingest or admin, not `{}`", body.role)))?;
    let name = body.name.as_deref().map(|n| super::sites::validate_name(n, "token")).transpose()?;
    let (row, secret) = tokens::create(&state.db, role, name.as_deref()).await?;
    Ok((StatusCode::CREATED, axum::Json(NewToken { token: row.into(), secret })))
}

/// List tokens.
#[utoipa::path(get, path = "/api/v1/tokens", tag = "tokens", responses((status = 200, body = Vec<Token>), (status = 403, body = Problem)))]
async fn list_tokens(_auth: Authorized<Admin>, State(state): State<AppState>) -> Result<axum::Json<Vec<Token>>, ApiError> {
    Ok(axum::Json(tokens::list(&state.db).await?.into_iter().map(Token::from).collect()))
}

/// Revoke a token.
#[utoipa::path(delete, path = "/api/v1/tokens/{tid}", tag = "tokens", params(("tid" = String, Path, description = "token id")),
    responses((status = 204), (status = 404, body = Problem)))]
async fn revoke_token(
    _auth: Authorized<Admin>,
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
) -> Result<StatusCode, ApiError> {
    if tokens::revoke(&state.db, &id).await? { Ok(StatusCode::NO_CONTENT) } else { Err(ApiError::not_found(format!("no token with id `{id}`"))) }
}
