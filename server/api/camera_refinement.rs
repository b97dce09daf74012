//! `POST /api/v1/sites/{id}/cameras/refine`: refine the site's camera poses from the people two or
//! more of them saw at once in the newest minutes of its ingest log ([`crate::twin::refine`]).
//!
//! The handler only checks the request and maps the service's refusals onto statuses: a site not
//! ready for it (no map, fewer than two cameras, a refinement already running) is a 409, a window
//! that holds nothing usable (no frames, too few shared sightings, too many frames) a 422. The
//! answer is the per-camera result, also for a `dry_run`, which stores nothing.

use axum::extract::State;
use serde::Deserialize;
use utoipa::IntoParams;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Authorized, Ingest};
use super::error::{ApiError, Problem};
use super::extract::{ApiPath, ApiQuery};
use super::sites::require_site;
use crate::twin::refine::{RefineError, RefineRequest, SiteRefinement};

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(refine_cameras))
}

/// Settings of a refinement.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
pub struct RefineParams {
    /// Seconds of the newest logged frames to refine from (site clock). Default 600, at most 3600.
    window_s: Option<f64>,
    /// Report what the refinement would do without storing it. Default false.
    dry_run: Option<bool>,
}

impl From<RefineError> for ApiError {
    fn from(e: RefineError) -> Self {
        match e {
            RefineError::Busy(_) | RefineError::NoMap(_) | RefineError::TooFewCameras { .. } => ApiError::conflict(e.to_string()),
            RefineError::EmptyWindow { .. } | RefineError::TooManyFrames { .. } | RefineError::TooFewSightings { .. } => {
                ApiError::unprocessable(e.to_string())
            }
            RefineError::Storage(s) => s.into(),
            RefineError::Failed(cause) => ApiError::internal(cause),
        }
    }
}

/// Refine the site's camera poses from the people its cameras saw together, and store the poses
/// that moved (their entry, clicks and intrinsics stay; their calibration report says
/// `source: refinement`). Runs the live pipeline's first pass over the window: seconds to minutes.
#[utoipa::path(post, path = "/api/v1/sites/{id}/cameras/refine", tag = "cameras",
    params(("id" = String, Path, description = "site id"), RefineParams),
    responses((status = 200, body = SiteRefinement), (status = 400, body = Problem), (status = 404, body = Problem),
        (status = 409, body = Problem), (status = 422, body = Problem)))]
async fn refine_cameras(
    _auth: Authorized<Ingest>,
    State(state): State<AppState>,
    ApiPath(site_id): ApiPath<String>,
    ApiQuery(params): ApiQuery<RefineParams>,
) -> Result<axum::Json<SiteRefinement>, ApiError> {
    require_site(&state, &site_id).await?;
    let request = RefineRequest::new(params.window_s, params.dry_run.unwrap_or(false)).map_err(ApiError::bad_request)?;
    Ok(axum::Json(state.refiner.refine(&site_id, request).await?))
}
