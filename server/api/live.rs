//! `GET /api/v1/sites/{id}/live`: the websocket of a site's fused positions (see `live::session`
//! for the messages). Everything that can be refused is refused before the upgrade, as a problem
//! document: the token, the site, the filter, and a request that is not a websocket handshake.

use axum::extract::State;
use axum::extract::ws::{WebSocketUpgrade, rejection::WebSocketUpgradeRejection};
use axum::response::Response;
use serde::Deserialize;
use utoipa::IntoParams;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Authorized, Viewer};
use super::error::{ApiError, Problem};
use super::extract::{ApiPath, ApiQuery, websocket};
use super::sites::require_site;
use crate::live::{Filter, session};

/// Largest message a live client may send, bytes.
const CLIENT_MESSAGE_LIMIT: usize = 64 << 10;

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(live))
}

/// Query of the live websocket.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
pub struct LiveParams {
    /// Only these classes, comma-separated (`person,truck`).
    class: Option<String>,
    /// Only objects inside this site-frame box: `minx,miny,maxx,maxy` in metres.
    bbox: Option<String>,
    /// The bearer token, for clients that cannot set headers on a websocket (browsers).
    #[allow(dead_code)]
    access_token: Option<String>,
}

/// Live fused positions of a site over websocket: a `snapshot` message, then a `step` message per
/// newer fusion step the client can take (`skipped` counts the ones it missed). Each carries the
/// step's `site_id`, `t`, `map_version` and `objects` (site frame and WGS84).
#[utoipa::path(get, path = "/api/v1/sites/{id}/live", tag = "live",
    params(("id" = String, Path, description = "site id"), LiveParams),
    responses((status = 101, description = "switching to the websocket protocol"), (status = 400, body = Problem),
        (status = 401, body = Problem), (status = 404, body = Problem)))]
async fn live(
    _auth: Authorized<Viewer>,
    State(state): State<AppState>,
    ApiPath(site_id): ApiPath<String>,
    ApiQuery(params): ApiQuery<LiveParams>,
    upgrade: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Result<Response, ApiError> {
    let filter = Filter::parse(params.class.as_deref(), params.bbox.as_deref()).map_err(ApiError::bad_request)?;
    require_site(&state, &site_id).await?;
    let upgrade = websocket(upgrade)?;
    let hub = state.live.clone();
    // Clients only ever send pongs and closes: refuse anything large rather than buffer it.
    let upgrade = upgrade.max_message_size(CLIENT_MESSAGE_LIMIT).max_frame_size(CLIENT_MESSAGE_LIMIT);
    Ok(upgrade.on_upgrade(move |socket| session::run(socket, hub, site_id, filter)))
}
