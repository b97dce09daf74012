//! The HTTP API: one module per resource, each owning its routes and request/response types, merged
//! here into one router with the OpenAPI document generated from the same handler annotations (so a
//! route cannot exist without being documented).

pub mod auth;
mod camera_refinement;
mod camera_view;
pub mod cameras;
pub mod clouds;
pub mod error;
pub mod extract;
mod health;
mod ingest;
mod live;
mod map;
mod middleware;
pub mod objects;
pub mod registrations;
pub mod sites;
mod tokens;
mod trajectory;
mod upload;
mod video;
mod web;

use std::sync::Arc;

use axum::Router;
use axum::extract::DefaultBodyLimit;
use utoipa::openapi::security::{Http, HttpAuthScheme, SecurityScheme};
use utoipa::{Modify, OpenApi};
use utoipa_axum::router::OpenApiRouter;

pub use camera_view::ViewTurns;
use crate::config::ServerConfig;
use crate::files::DataDir;
use crate::jobs::Jobs;
use crate::metrics::Metrics;
use crate::storage::Db;

/// Everything a handler may need, passed explicitly (cheap to clone).
#[derive(Clone)]
pub struct AppState {
    /// The database.
    pub db: Db,
    /// The data directory's layout.
    pub files: DataDir,
    /// The validated configuration.
    pub config: Arc<ServerConfig>,
    /// Process metrics.
    pub metrics: Arc<Metrics>,
    /// Background work queue.
    pub jobs: Jobs,
    /// Notices that a site's cameras or map changed.
    pub changes: Arc<crate::twin::Changes>,
    /// Fan-out of fused steps to live websocket clients.
    pub live: Arc<crate::live::LiveHub>,
    /// Camera ingest and the per-site live pipelines.
    pub ingest: Arc<crate::ingest::Ingest>,
    /// The fused object database's writer.
    pub objects: crate::objects::ObjectStore,
    /// Site maps: builds, versions and the cached ray-marching surface.
    pub maps: Arc<crate::map::SiteMaps>,
    /// The registration job runner.
    pub registrations: Arc<crate::jobs::registrations::Registrations>,
    /// Cameras that send images: their feeds and the detector they share.
    pub vision: Arc<crate::vision::Vision>,
    /// Refinement of the cameras' poses from the people they saw together.
    pub refiner: Arc<crate::twin::refine::CameraRefiner>,
    /// The line of camera views waiting to be marched into the map.
    pub views: ViewTurns,
}

#[derive(OpenApi)]
#[openapi(
    info(title = "sitetwin", description = "Construction-site digital twin server. Errors are application/problem+json."),
    components(schemas(error::Problem)),
    modifiers(&BearerAuth),
    security(("bearer" = []))
)]
struct ApiDoc;

struct BearerAuth;

impl Modify for BearerAuth {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme("bearer", SecurityScheme::Http(Http::new(HttpAuthScheme::Bearer)));
    }
}

/// JSON bodies are small; only the upload route takes large bodies, and it streams them.
const JSON_BODY_LIMIT: usize = 1 << 20;

/// The routes and the OpenAPI document describing exactly them.
pub fn routes() -> (Router<AppState>, utoipa::openapi::OpenApi) {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .merge(health::router())
        .merge(sites::router())
        .merge(clouds::router())
        .merge(cameras::router())
        .merge(camera_refinement::router())
        .merge(camera_view::router())
        .merge(live::router())
        .merge(registrations::router())
        .merge(map::router())
        .merge(tokens::router())
        .merge(ingest::router())
        .merge(video::router())
        .merge(objects::router())
        .merge(trajectory::router())
        .split_for_parts()
}

/// The complete application: routes, the OpenAPI endpoint, fallbacks and middleware.
pub fn app(state: AppState) -> Router {
    let (router, openapi) = routes();
    let openapi = Arc::new(openapi);
    router
        .route("/", axum::routing::get(web::index))
        .route("/web/{*path}", axum::routing::get(web::file))
        .route(
            "/api/v1/openapi.json",
            axum::routing::get(move || {
                let doc = openapi.clone();
                async move { axum::Json(doc.as_ref().clone()) }
            }),
        )
        .fallback(|| async { error::ApiError::not_found("no such endpoint; see /api/v1/openapi.json") })
        .method_not_allowed_fallback(|| async {
            error::ApiError::new(axum::http::StatusCode::METHOD_NOT_ALLOWED, "method-not-allowed", "this endpoint does not take that method")
        })
        .layer(DefaultBodyLimit::max(JSON_BODY_LIMIT))
        .layer(axum::middleware::from_fn_with_state(state.clone(), middleware::observe))
        .with_state(state)
}
