//! `GET /api/v1/cameras/{cid}/view`: what a camera sees of the site map, with occlusion.
//!
//! A safety manager asks which ground each camera covers and what a truck or a container hides
//! from it. The answer is a grid of the image's pixels, each marched into the site's current map
//! (the live pipeline's cached surface) as its foot rays are: the map point it sees, how far, and
//! whether that point is ground (within [`GROUND_BAND`] of the terrain model) or something standing
//! on it. The grid's rays go in one [`SurfaceMap::march_batch`] on the blocking pool, which orders
//! them by where they land, so a fine grid costs milliseconds.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use axum::extract::State;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use sitetwin_tracking::surface::{RayOutcome, SurfaceMap};
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Authorized, Viewer};
use super::cameras::require_camera;
use super::error::{ApiError, Problem};
use super::extract::{ApiPath, ApiQuery};

/// Most samples per axis, and in all: 256 × 256 pixels of a view are finer than any screen needs.
const MAX_PER_AXIS: u32 = 256;
const MAX_SAMPLES: u32 = 256 * 256;
/// A hit this close to the terrain model's height (metres) is ground.
const GROUND_BAND: f64 = 0.3;
/// Most views in line at once: one marching, the rest waiting their turn. A view of the largest
/// grid takes both cores for tens of milliseconds (65 ms on the paper map), so the last in line
/// waits about half a second; past that a request is refused with 503 and `Retry-After`, rather
/// than a burst of viewers queueing without bound.
const MAX_IN_LINE: usize = 8;

/// Whose turn it is to march a view (see [`MAX_IN_LINE`]). Views go one at a time: a burst of them
/// must not starve the live pipeline's foot rays, which march on the same cores.
#[derive(Clone)]
pub struct ViewTurns {
    marching: Arc<Semaphore>,
    in_line: Arc<AtomicUsize>,
}

impl Default for ViewTurns {
    fn default() -> Self {
        ViewTurns { marching: Arc::new(Semaphore::new(1)), in_line: Arc::new(AtomicUsize::new(0)) }
    }
}

/// A view's place in line, then its turn to march; it gives both up when dropped, which is when
/// the march ends (it moves into the blocking task), not when the client leaves.
struct Turn {
    _place: Place,
    _marching: OwnedSemaphorePermit,
}

/// One of the [`MAX_IN_LINE`] places.
struct Place(Arc<AtomicUsize>);

impl Drop for Place {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::AcqRel);
    }
}

impl ViewTurns {
    /// Waits for this view's turn; refused at once (503) when the line is full.
    async fn take(&self) -> Result<Turn, ApiError> {
        let ahead = self.in_line.fetch_add(1, Ordering::AcqRel);
        let place = Place(self.in_line.clone());
        if ahead >= MAX_IN_LINE {
            return Err(ApiError::busy(format!("{ahead} camera views are already being marched or waiting; try again in a second")));
        }
        let marching = self.marching.clone().acquire_owned().await.map_err(ApiError::internal)?;
        Ok(Turn { _place: place, _marching: marching })
    }
}

pub(super) fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(camera_view))
}

/// The pixel grid of a view.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
pub struct ViewParams {
    /// Samples across the image, 1–256. Default 64.
    cols: Option<u32>,
    /// Samples down the image, 1–256. Default 36. At most 65 536 samples in all.
    rows: Option<u32>,
    /// `false` (default): the centres of a `cols × rows` grid of cells over the image. `true`: the
    /// grid's nodes from corner to corner of the image (`cols`, `rows` ≥ 2), for a mesh whose
    /// outline is the image's edge.
    corners: Option<bool>,
}

/// What one pixel of the grid sees.
#[derive(Debug, Serialize, ToSchema)]
pub struct ViewSample {
    /// The pixel (u right, v down; pixel centres at integers as OpenCV's, so the image spans
    /// `[−0.5, width − 0.5] × [−0.5, height − 0.5]`).
    pub pixel: [f64; 2],
    /// `hit` (the ray meets the map), `left_map` (it leaves the map's bounds: sky, or past the
    /// mapped area), `out_of_range` (nothing within 300 m), `outside` (it never enters the map) or
    /// `no_ray` (the pixel has no ray, e.g. outside the distortion model's valid field).
    pub outcome: &'static str,
    /// The map point seen, site frame (ENU metres); only for a hit.
    pub point: Option<[f64; 3]>,
    /// Its distance from the camera centre, metres; only for a hit.
    pub range: Option<f64>,
    /// Whether the point is ground (within 0.3 m of the terrain model) rather than something on it;
    /// only for a hit, and null where the terrain model has no height.
    pub ground: Option<bool>,
}

/// A camera's view of the current site map.
#[derive(Debug, Serialize, ToSchema)]
pub struct CameraView {
    /// The camera id.
    pub camera_id: String,
    /// The map version marched into.
    pub map_version: i64,
    /// The camera centre, site frame.
    pub centre: [f64; 3],
    /// Grid size.
    pub cols: u32,
    /// Grid size.
    pub rows: u32,
    /// Whether the samples are the grid's nodes (corner to corner) rather than its cells' centres.
    pub corners: bool,
    /// How many samples hit the map, and how many of those are ground.
    pub hits: usize,
    /// See `hits`.
    pub ground_hits: usize,
    /// `cols × rows` samples, row by row from the top left.
    pub samples: Vec<ViewSample>,
}

/// What a camera sees of the site's current map: a grid of its pixels marched into the map, with
/// the point each one sees and whether it is ground. A 409 when the site has no map yet; a 503
/// (with `Retry-After`) when 8 views are already marching or waiting.
#[utoipa::path(get, path = "/api/v1/cameras/{cid}/view", tag = "cameras",
    params(("cid" = String, Path, description = "camera id"), ViewParams),
    responses((status = 200, body = CameraView), (status = 400, body = Problem), (status = 404, body = Problem),
        (status = 409, body = Problem), (status = 503, body = Problem)))]
async fn camera_view(
    _auth: Authorized<Viewer>,
    State(state): State<AppState>,
    ApiPath(id): ApiPath<String>,
    ApiQuery(params): ApiQuery<ViewParams>,
) -> Result<axum::Json<CameraView>, ApiError> {
    let (cols, rows, corners) = (params.cols.unwrap_or(64), params.rows.unwrap_or(36), params.corners.unwrap_or(false));
    let least = if corners { 2 } else { 1 };
    if !(least..=MAX_PER_AXIS).contains(&cols) || !(least..=MAX_PER_AXIS).contains(&rows) || cols * rows > MAX_SAMPLES {
        let with = if corners { " with corners=true" } else { "" };
        return Err(ApiError::bad_request(format!(
            "cols and rows must each be {least}–{MAX_PER_AXIS}{with} (at most {MAX_SAMPLES} samples); got {cols} × {rows}"
        )));
    }
    let row = require_camera(&state, &id).await?;
    let surface = state.maps.surface(&state.db, &row.site_id).await.map_err(ApiError::internal)?.ok_or_else(|| {
        ApiError::conflict(format!("site `{}` has no map yet: upload its clouds and build one (POST /api/v1/sites/{}/map)", row.site_id, row.site_id))
    })?;
    let camera = row.camera();
    let centre = camera.centre();
    let map = surface.surface.clone();
    let (width, height) = (row.record.width as f64, row.record.height as f64);
    let turn = state.views.take().await?;
    let samples = tokio::task::spawn_blocking(move || {
        let _turn = turn;
        // Pixel centres are at integers: the image spans [−0.5, side − 0.5] on each axis.
        let at =
            |k: u32, n: u32, side: f64| if corners { -0.5 + side * k as f64 / (n - 1) as f64 } else { -0.5 + side * (k as f64 + 0.5) / n as f64 };
        let pixels: Vec<Vector2<f64>> =
            (0..rows).flat_map(|j| (0..cols).map(move |i| Vector2::new(at(i, cols, width), at(j, rows, height)))).collect();
        let rays: Vec<Option<_>> = pixels.iter().map(|p| camera.pixel_to_ray(p)).collect();
        let marched = map.march_batch(&rays.iter().flatten().copied().collect::<Vec<_>>());
        let mut outcomes = marched.into_iter();
        pixels.iter().zip(&rays).map(|(p, ray)| sample(&map, p, ray.as_ref().and_then(|_| outcomes.next()))).collect::<Vec<_>>()
    })
    .await
    .map_err(|e| ApiError::internal(format!("marching the view crashed: {e}")))?;
    let hits = samples.iter().filter(|s| s.point.is_some()).count();
    let ground_hits = samples.iter().filter(|s| s.ground == Some(true)).count();
    Ok(axum::Json(CameraView {
        camera_id: row.id,
        map_version: surface.version,
        centre: [centre.x, centre.y, centre.z],
        cols,
        rows,
        corners,
        hits,
        ground_hits,
        samples,
    }))
}

/// The sample of pixel `p` from its ray's outcome (`None`: the pixel has no ray).
fn sample(map: &SurfaceMap, p: &Vector2<f64>, outcome: Option<RayOutcome>) -> ViewSample {
    let mut s = ViewSample { pixel: [p.x, p.y], outcome: "no_ray", point: None, range: None, ground: None };
    s.outcome = match outcome {
        None | Some(RayOutcome::InvalidRay) => "no_ray",
        Some(RayOutcome::Hit(h)) => {
            s.point = Some([h.point.x, h.point.y, h.point.z]);
            s.range = Some(h.range);
            s.ground = map.ground_height(h.point.x, h.point.y).map(|g| (h.point.z - g).abs() <= GROUND_BAND);
            "hit"
        }
        Some(RayOutcome::LeftMap { .. }) => "left_map",
        Some(RayOutcome::OutOfRange) => "out_of_range",
        Some(RayOutcome::StartsOutside) => "outside",
    };
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    async fn in_line_reaches(turns: &ViewTurns, n: usize) {
        while turns.in_line.load(Ordering::Acquire) != n {
            tokio::task::yield_now().await;
        }
    }

    #[tokio::test]
    async fn views_march_one_at_a_time_and_a_full_line_is_refused() {
        let turns = ViewTurns::default();
        let first = turns.take().await.expect("an empty line gives a turn at once");
        let mut waiting: Vec<_> = (1..MAX_IN_LINE)
            .map(|_| {
                let turns = turns.clone();
                tokio::spawn(async move { turns.take().await.map(drop) })
            })
            .collect();
        in_line_reaches(&turns, MAX_IN_LINE).await;
        assert_eq!(turns.marching.available_permits(), 0, "the others wait while one marches");

        let refused = turns.take().await.err().expect("a full line refuses");
        assert_eq!(refused.status(), axum::http::StatusCode::SERVICE_UNAVAILABLE);
        assert_eq!(turns.in_line.load(Ordering::Acquire), MAX_IN_LINE, "the refused request takes no place");

        // A client that leaves while waiting gives its place up.
        waiting.pop().expect("waiting views").abort();
        in_line_reaches(&turns, MAX_IN_LINE - 1).await;

        drop(first);
        for view in waiting {
            view.await.expect("task").expect("each waiting view gets its turn");
        }
        assert_eq!(turns.in_line.load(Ordering::Acquire), 0);
        assert_eq!(turns.marching.available_permits(), 1);
    }
}
