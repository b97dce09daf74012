//! The fused object database and the history API, on SQLite and PostgreSQL: steps go in through
//! `ObjectStore` exactly as the live pipeline hands them over, and every endpoint is checked against
//! the steps that were written (positions, WGS84, formats, pagination, down-sampling, `at=`
//! semantics, filters, idempotent re-writes, smoothed revisions, retention, refusals).

mod common;

use std::sync::Arc;
use std::time::Duration;

use common::{TestApp, json_request, request};
use nalgebra::Point3;
use serde_json::{Value, json};
use sitetwin::objects::{ObjectStore, StoreConfig, StoreError};
use sitetwin::twin::{FusedPosition, FusedStep, SourceRef};
use sitetwin_registration::geodesy::Geodetic;
use sitetwin_registration::geodesy::ecef::{ecef_to_geodetic, enu_to_ecef};

/// Site clock origin of the scenario: 2023-11-14T22:13:20Z.
const T0: f64 = 1_700_000_000.0;
/// Steps per second and duration of the scenario.
const HZ: usize = 10;
const SECONDS: usize = 60;

const ORIGIN: Geodetic = Geodetic { lat: 47.3769, lon: 8.5417, h: 408.0 };

fn wgs84(p: [f64; 3]) -> [f64; 3] {
    let g = ecef_to_geodetic(&enu_to_ecef(&ORIGIN, &Point3::new(p[0], p[1], p[2])));
    [g.lat, g.lon, g.h]
}

/// Three objects on one site: `walker` (person) walks east at 1 m/s along y = 5 the whole minute,
/// seen by cam0 track 1 then cam1 track 7 after 30 s; `truck` stands at (50, 50) the whole minute;
/// `visitor` (person) is there only from 20 s to 40 s, at (-10, -10 + t - 20).
struct Scenario {
    site: String,
    walker: String,
    truck: String,
    visitor: String,
    steps: Vec<Arc<FusedStep>>,
}

fn t_of(i: usize) -> f64 {
    T0 + i as f64 / HZ as f64
}

fn object(id: &str, class: &str, p: [f64; 3], v: [f64; 3], k: usize, sources: Vec<SourceRef>) -> FusedPosition {
    let s = 0.01 * (1 + k % 7) as f64;
    FusedPosition {
        id: id.into(),
        class: class.into(),
        position: p,
        wgs84: wgs84(p),
        covariance: [[s, 0.001, 0.002], [0.001, 2.0 * s, 0.003], [0.002, 0.003, 3.0 * s]],
        velocity: v,
        method: if k.is_multiple_of(5) { "triangulated".into() } else { "raymarch".into() },
        predicted: k.is_multiple_of(11),
        degraded: k.is_multiple_of(13),
        sources,
    }
}

fn src(camera: &str, track: u64) -> SourceRef {
    SourceRef { camera_id: format!("cam_{camera}"), camera: camera.into(), track }
}

fn scenario(site: &str) -> Scenario {
    let walker = format!("obj_walker{}", &site[5..9]);
    let truck = format!("obj_truck{}", &site[5..9]);
    let visitor = format!("obj_visitor{}", &site[5..9]);
    let mut steps = Vec::new();
    for i in 0..HZ * SECONDS {
        let s = i as f64 / HZ as f64;
        let cam = if s < 30.0 { src("cam0", 1) } else { src("cam1", 7) };
        let mut objects = vec![
            object(&walker, "person", [s, 5.0, 0.1], [1.0, 0.0, 0.0], i, vec![cam]),
            object(&truck, "truck", [50.0, 50.0, 0.0], [0.0; 3], i + 3, vec![src("cam0", 2), src("cam1", 3)]),
        ];
        if (20.0..=40.0).contains(&s) {
            objects.push(object(&visitor, "person", [-10.0, -10.0 + s - 20.0, 0.0], [0.0, 1.0, 0.0], i + 1, vec![src("cam1", 9)]));
        }
        steps.push(Arc::new(FusedStep { site_id: site.into(), t: t_of(i), map_version: Some(3), objects }));
    }
    Scenario { site: site.into(), walker, truck, visitor, steps }
}

async fn new_site(app: &TestApp, name: &str) -> String {
    let (s, site) = app.json(json_request("POST", "/api/v1/sites", json!({"name": name, "origin": {"lat": ORIGIN.lat, "lon": ORIGIN.lon, "h": ORIGIN.h}}))).await;
    assert_eq!(s, 201);
    site["id"].as_str().unwrap().to_string()
}

async fn stored_scenario(app: &TestApp, name: &str) -> Scenario {
    let site = new_site(app, name).await;
    let sc = scenario(&site);
    for s in &sc.steps {
        app.state.objects.write(s.clone()).await.unwrap();
    }
    app.state.objects.flush().await.unwrap();
    sc
}

async fn get(app: &TestApp, uri: &str) -> Value {
    let (s, v) = app.json(request("GET", uri)).await;
    assert_eq!(s, 200, "{uri}: {v}");
    v
}

/// The input position of `id` at step `i`.
fn input<'a>(sc: &'a Scenario, id: &str, i: usize) -> &'a FusedPosition {
    sc.steps[i].objects.iter().find(|o| o.id == id).unwrap()
}

fn step_index(t: f64) -> usize {
    let i = ((t - T0) * HZ as f64).round();
    assert!((t - t_of(i as usize)).abs() < 1e-6, "t {t} is not a step time");
    i as usize
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn close(a: f64, b: f64, what: &str) {
    assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()), "{what}: {a} vs {b}");
}

/// A JSON point equals the input it came from, field by field.
fn check_point(sc: &Scenario, id: &str, p: &Value) {
    let i = step_index(f(&p["t"]));
    let want = input(sc, id, i);
    for k in 0..3 {
        close(f(&p["position"][k]), want.position[k], "position");
        close(f(&p["velocity"][k]), want.velocity[k], "velocity");
        for j in 0..3 {
            close(f(&p["covariance"][k][j]), want.covariance[k][j], "covariance");
        }
    }
    close(f(&p["wgs84"]["lat"]), want.wgs84[0], "lat");
    close(f(&p["wgs84"]["lon"]), want.wgs84[1], "lon");
    close(f(&p["wgs84"]["h"]), want.wgs84[2], "h");
    assert_eq!(p["method"], want.method.as_str());
    assert_eq!(p["predicted"], want.predicted);
    assert_eq!(p["degraded"], want.degraded);
    assert_eq!(p["smoothed"], false, "stored as the live step gave it");
    assert_eq!(p["map_version"], 3);
    let sources: Vec<(String, String, u64)> = p["sources"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| (s["camera_id"].as_str().unwrap().into(), s["camera"].as_str().unwrap().into(), s["track"].as_u64().unwrap()))
        .collect();
    let want_sources: Vec<(String, String, u64)> = want.sources.iter().map(|s| (s.camera_id.clone(), s.camera.clone(), s.track)).collect();
    assert_eq!(sources, want_sources);
    assert_eq!(p["time"].as_str().unwrap(), sitetwin::timestamps::rfc3339((t_of(i) * 1e6).round() as i64));
}

/// Walks every page of a trajectory query; returns the pages.
async fn walk(app: &TestApp, base: &str) -> Vec<Value> {
    let mut pages = Vec::new();
    let mut uri = base.to_string();
    loop {
        let page = get(app, &uri).await;
        let next = page["next_cursor"].as_str().map(str::to_string);
        pages.push(page);
        match next {
            Some(c) => uri = format!("{base}&cursor={c}"),
            None => return pages,
        }
        assert!(pages.len() < 1000, "pagination does not end");
    }
}

async fn trajectories_in_every_format(app: &TestApp) {
    let sc = stored_scenario(app, "trajectories").await;
    let n = HZ * SECONDS;
    assert_eq!(app.state.objects.last_t(&sc.site).await.unwrap(), Some((t_of(n - 1) * 1e6).round() as i64));
    assert_eq!(app.state.objects.last_t("site_nothing").await.unwrap(), None);

    // The object: class, first/last seen, the two camera tracks bound to the walker, latest position.
    let o = get(app, &format!("/api/v1/objects/{}", sc.walker)).await;
    assert_eq!(o["class"], "person");
    assert_eq!(o["site_id"], sc.site.as_str());
    close(f(&o["first_t"]), T0, "first_t");
    close(f(&o["last_t"]), t_of(n - 1), "last_t");
    let bindings = o["bindings"].as_array().unwrap();
    assert_eq!(bindings.len(), 2);
    assert_eq!((bindings[0]["camera"].as_str().unwrap(), bindings[0]["track"].as_i64().unwrap()), ("cam0", 1));
    assert_eq!((bindings[1]["camera"].as_str().unwrap(), bindings[1]["track"].as_i64().unwrap()), ("cam1", 7));
    assert_eq!(bindings[0]["last_seen"].as_str().unwrap(), sitetwin::timestamps::rfc3339(((T0 + 29.9) * 1e6).round() as i64));
    check_point(&sc, &sc.walker, &o["latest"]);
    close(f(&o["latest"]["t"]), t_of(n - 1), "latest");

    // JSON, paginated by 77: every row exactly once, in time order, equal to the input.
    let pages = walk(app, &format!("/api/v1/objects/{}/trajectory?limit=77", sc.walker)).await;
    assert_eq!(pages.len(), n.div_ceil(77));
    let mut seen = Vec::new();
    for page in &pages {
        assert!(page["points"].as_array().unwrap().len() <= 77);
        for p in page["points"].as_array().unwrap() {
            check_point(&sc, &sc.walker, p);
            seen.push(step_index(f(&p["t"])));
        }
    }
    assert_eq!(seen, (0..n).collect::<Vec<_>>());

    // A range given in RFC 3339 and in seconds gives the same inclusive slice.
    let a = get(app, &format!("/api/v1/objects/{}/trajectory?from=2023-11-14T22:13:30Z&to={}", sc.visitor, T0 + 25.0)).await;
    let pts = a["points"].as_array().unwrap();
    assert_eq!(pts.len(), 51, "20 s … 25 s at 10 Hz, both ends included");
    close(f(&pts[0]["t"]), T0 + 20.0, "first of the visitor");
    close(f(&pts[50]["t"]), T0 + 25.0, "inclusive end");

    // lastN: the newest N, oldest first.
    let last = get(app, &format!("/api/v1/objects/{}/trajectory?lastN=3", sc.truck)).await;
    let ts: Vec<usize> = last["points"].as_array().unwrap().iter().map(|p| step_index(f(&p["t"]))).collect();
    assert_eq!(ts, vec![n - 3, n - 2, n - 1]);
    let last = get(app, &format!("/api/v1/objects/{}/trajectory?lastN=2&to={}", sc.truck, T0 + 10.0)).await;
    let ts: Vec<usize> = last["points"].as_array().unwrap().iter().map(|p| step_index(f(&p["t"]))).collect();
    assert_eq!(ts, vec![99, 100]);

    // GeoJSON: a Feature with a WGS84 LineString [lon, lat, h] and the times index for index.
    let (s, headers, body) = app.send(request("GET", &format!("/api/v1/objects/{}/trajectory?format=geojson&from={}&to={}", sc.walker, T0, T0 + 9.95))).await;
    assert_eq!(s, 200);
    assert_eq!(headers.get("content-type").unwrap(), "application/geo+json");
    let g: Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(g["type"], "Feature");
    assert_eq!(g["geometry"]["type"], "LineString");
    let coords = g["geometry"]["coordinates"].as_array().unwrap();
    let times = g["properties"]["times"].as_array().unwrap();
    let t = g["properties"]["t"].as_array().unwrap();
    assert_eq!(coords.len(), 100);
    assert_eq!(times.len(), 100);
    for (k, c) in coords.iter().enumerate() {
        let i = step_index(f(&t[k]));
        assert_eq!(i, k);
        let want = input(&sc, &sc.walker, i).wgs84;
        let c = c.as_array().unwrap();
        assert_eq!(c.len(), 3);
        close(f(&c[0]), want[1], "geojson lon");
        close(f(&c[1]), want[0], "geojson lat");
        close(f(&c[2]), want[2], "geojson h");
        assert_eq!(sitetwin::timestamps::parse_rfc3339(times[k].as_str().unwrap()), Some((t_of(i) * 1e6).round() as i64));
    }
    // The walker moves 1 m/s east: longitude grows, latitude stays (to ~1e-7°).
    assert!(f(&coords[99][0]) > f(&coords[0][0]));
    assert!((f(&coords[99][1]) - f(&coords[0][1])).abs() < 1e-6);
    let one = get(app, &format!("/api/v1/objects/{}/trajectory?format=geojson&lastN=1", sc.walker)).await;
    assert_eq!(one["geometry"]["type"], "Point");

    // MF-JSON: a Feature whose temporalGeometry is a MovingPoint.
    let m = get(app, &format!("/api/v1/objects/{}/trajectory?format=mfjson&limit=50", sc.visitor)).await;
    assert_eq!(m["type"], "Feature");
    let tg = &m["temporalGeometry"];
    assert_eq!(tg["type"], "MovingPoint");
    assert_eq!(tg["interpolation"], "Linear");
    let coords = tg["coordinates"].as_array().unwrap();
    let datetimes = tg["datetimes"].as_array().unwrap();
    assert_eq!(coords.len(), 50);
    assert_eq!(datetimes.len(), 50);
    for (k, (c, d)) in coords.iter().zip(datetimes).enumerate() {
        let t_us = sitetwin::timestamps::parse_rfc3339(d.as_str().unwrap()).unwrap();
        let i = step_index(t_us as f64 / 1e6);
        assert_eq!(i, 200 + k);
        let want = input(&sc, &sc.visitor, i).wgs84;
        close(f(&c[0]), want[1], "mf lon");
        close(f(&c[1]), want[0], "mf lat");
        close(f(&c[2]), want[2], "mf h");
    }
    assert_eq!(m["time"][0], datetimes[0]);
    assert!(m["next_cursor"].is_string());
    assert_eq!(m["crs"]["type"], "Name");
}
on_both_backends!(trajectories_in_every_format, trajectories_in_every_format);

async fn downsampling_bounds_and_pages(app: &TestApp) {
    let sc = stored_scenario(app, "downsampling").await;
    let base = format!("/api/v1/objects/{}/trajectory?from={}&to={}&max_points=7", sc.walker, T0, T0 + 59.9);
    let all = get(app, &base).await;
    let pts = all["points"].as_array().unwrap();
    assert_eq!(pts.len(), 7, "600 positions in 7 buckets, all non-empty");
    // Bucket k is [T0 + k·w, T0 + (k+1)·w) with w = ceil(span/7); its first position is returned.
    let span_us = (59.9e6_f64).round() as i64 + 1;
    let w = (span_us + 6) / 7;
    for (k, p) in pts.iter().enumerate() {
        let t_us = ((f(&p["t"]) - T0) * 1e6).round() as i64;
        assert_eq!(t_us / w, k as i64, "one point per bucket, in order");
        let first_step_in_bucket = ((k as i64 * w) + 99_999) / 100_000 * 100_000;
        assert_eq!(t_us, first_step_in_bucket, "the first position of bucket {k}");
        check_point(&sc, &sc.walker, p);
    }
    // Paging through the down-sampled range yields the same points, once each.
    let pages = walk(app, &format!("{base}&limit=3")).await;
    assert_eq!(pages.len(), 3);
    let paged: Vec<f64> = pages.iter().flat_map(|p| p["points"].as_array().unwrap().iter().map(|q| f(&q["t"])).collect::<Vec<_>>()).collect();
    let whole: Vec<f64> = pts.iter().map(|q| f(&q["t"])).collect();
    assert_eq!(paged, whole);
    // The visitor has positions only in 20–40 s: empty buckets give nothing, never more than asked.
    let v = get(app, &format!("/api/v1/objects/{}/trajectory?from={}&to={}&max_points=6", sc.visitor, T0, T0 + 59.9)).await;
    let vt: Vec<f64> = v["points"].as_array().unwrap().iter().map(|q| f(&q["t"]) - T0).collect();
    assert_eq!(vt.len(), 3, "buckets of ~9.98 s: those starting before 20 s, 29.95 s and 39.93 s: {vt:?}");
    close(vt[0], 20.0, "first visitor bucket");
}
on_both_backends!(downsampling_bounds_and_pages, downsampling_bounds_and_pages);

fn ids(listing: &Value) -> Vec<String> {
    listing["objects"].as_array().unwrap().iter().map(|o| o["id"].as_str().unwrap().to_string()).collect()
}

async fn snapshots_ranges_and_filters(app: &TestApp) {
    let sc = stored_scenario(app, "snapshots").await;
    let site = &sc.site;
    let sorted = |mut v: Vec<&String>| {
        v.sort();
        v.into_iter().cloned().collect::<Vec<String>>()
    };

    // at = 10.05 s: the latest position at or before it is the one at 10.0 s; the visitor is not yet there.
    let at = get(app, &format!("/api/v1/sites/{site}/objects?at={}", T0 + 10.05)).await;
    assert_eq!(ids(&at), sorted(vec![&sc.truck, &sc.walker]));
    let walker = at["objects"].as_array().unwrap().iter().find(|o| o["id"] == sc.walker.as_str()).unwrap();
    close(f(&walker["position"]["t"]), T0 + 10.0, "latest at or before at");
    check_point(&sc, &sc.walker, &walker["position"]);
    // An RFC 3339 `at` exactly on a step includes that step.
    let at = get(app, &format!("/api/v1/sites/{site}/objects?at=2023-11-14T22:13:50Z")).await;
    assert_eq!(ids(&at), sorted(vec![&sc.truck, &sc.visitor, &sc.walker]));
    let visitor = at["objects"].as_array().unwrap().iter().find(|o| o["id"] == sc.visitor.as_str()).unwrap();
    close(f(&visitor["position"]["t"]), T0 + 30.0, "at on a step");
    // 45 s: the visitor was last seen at 40 s, older than max_age 2 s; with max_age 10 it is there at 40 s.
    let at = get(app, &format!("/api/v1/sites/{site}/objects?at={}", T0 + 45.0)).await;
    assert_eq!(ids(&at), sorted(vec![&sc.truck, &sc.walker]));
    let at = get(app, &format!("/api/v1/sites/{site}/objects?at={}&max_age=10", T0 + 45.0)).await;
    let visitor = at["objects"].as_array().unwrap().iter().find(|o| o["id"] == sc.visitor.as_str()).unwrap();
    close(f(&visitor["position"]["t"]), T0 + 40.0, "visitor's last position");
    // Before anything and long after: nobody.
    assert!(ids(&get(app, &format!("/api/v1/sites/{site}/objects?at={}", T0 - 1.0)).await).is_empty());
    assert!(ids(&get(app, &format!("/api/v1/sites/{site}/objects?at={}", T0 + 70.0)).await).is_empty());

    // bbox and class filters on a snapshot.
    let at = get(app, &format!("/api/v1/sites/{site}/objects?at={}&bbox=40,40,60,60", T0 + 30.0)).await;
    assert_eq!(ids(&at), vec![sc.truck.clone()]);
    // The walker is at x = 30 at 30 s: a box around x 29.5–30.5 catches it then, not at 10 s.
    let at = get(app, &format!("/api/v1/sites/{site}/objects?at={}&bbox=29.5,4,30.5,6", T0 + 30.0)).await;
    assert_eq!(ids(&at), vec![sc.walker.clone()]);
    let at = get(app, &format!("/api/v1/sites/{site}/objects?at={}&bbox=29.5,4,30.5,6", T0 + 10.0)).await;
    assert!(ids(&at).is_empty());
    let at = get(app, &format!("/api/v1/sites/{site}/objects?at={}&class=truck", T0 + 30.0)).await;
    assert_eq!(ids(&at), vec![sc.truck.clone()]);
    let at = get(app, &format!("/api/v1/sites/{site}/objects?at={}&class=person,excavator", T0 + 30.0)).await;
    assert_eq!(ids(&at), sorted(vec![&sc.visitor, &sc.walker]));

    // Ranges: objects seen in [from, to] with first/last seen.
    let r = get(app, &format!("/api/v1/sites/{site}/objects?from={}&to={}", T0, T0 + 15.0)).await;
    assert_eq!(ids(&r), sorted(vec![&sc.truck, &sc.walker]));
    let r = get(app, &format!("/api/v1/sites/{site}/objects?from={}&to={}", T0 + 39.0, T0 + 50.0)).await;
    assert_eq!(ids(&r), sorted(vec![&sc.truck, &sc.visitor, &sc.walker]));
    let v = r["objects"].as_array().unwrap().iter().find(|o| o["id"] == sc.visitor.as_str()).unwrap();
    close(f(&v["first_t"]), T0 + 20.0, "visitor first seen");
    close(f(&v["last_t"]), T0 + 40.0, "visitor last seen");
    assert!(v.get("position").is_none());
    // With a bbox: the walker passes x 10–12 between 10 s and 12 s; first/last are those inside it.
    let r = get(app, &format!("/api/v1/sites/{site}/objects?from={}&to={}&bbox=10,0,12,10", T0, T0 + 59.9)).await;
    assert_eq!(ids(&r), vec![sc.walker.clone()]);
    let w = &r["objects"][0];
    close(f(&w["first_t"]), T0 + 10.0, "first inside the box");
    close(f(&w["last_t"]), T0 + 12.0, "last inside the box");
    let r = get(app, &format!("/api/v1/sites/{site}/objects?from={}&to={}&class=person", T0, T0 + 15.0)).await;
    assert_eq!(ids(&r), vec![sc.walker.clone()]);

    // Paging a listing one object at a time visits each once, in id order.
    let mut seen = Vec::new();
    let mut uri = format!("/api/v1/sites/{site}/objects?from={}&to={}&limit=1", T0, T0 + 59.9);
    loop {
        let page = get(app, &uri).await;
        seen.extend(ids(&page));
        match page["next_cursor"].as_str() {
            Some(c) => uri = format!("/api/v1/sites/{site}/objects?from={}&to={}&limit=1&cursor={c}", T0, T0 + 59.9),
            None => break,
        }
    }
    assert_eq!(seen, sorted(vec![&sc.truck, &sc.visitor, &sc.walker]));

    // Another site's objects never show up here.
    let other = stored_scenario(app, "another site").await;
    let at = get(app, &format!("/api/v1/sites/{site}/objects?at={}", T0 + 30.0)).await;
    assert!(!ids(&at).contains(&other.walker));
    assert_eq!(ids(&at).len(), 3);
}
on_both_backends!(snapshots_ranges_and_filters, snapshots_ranges_and_filters);

async fn rewrites_are_idempotent(app: &TestApp) {
    let sc = stored_scenario(app, "rewrites").await;
    // A re-delivery of everything (in another order), and of one step twice within a batch.
    for s in sc.steps.iter().rev() {
        app.state.objects.write(s.clone()).await.unwrap();
    }
    app.state.objects.write(sc.steps[5].clone()).await.unwrap();
    app.state.objects.write(sc.steps[5].clone()).await.unwrap();
    app.state.objects.flush().await.unwrap();
    let pages = walk(app, &format!("/api/v1/objects/{}/trajectory?limit=10000", sc.walker)).await;
    assert_eq!(pages.len(), 1);
    let times: Vec<usize> = pages[0]["points"].as_array().unwrap().iter().map(|p| step_index(f(&p["t"]))).collect();
    assert_eq!(times, (0..HZ * SECONDS).collect::<Vec<_>>());
    let o = get(app, &format!("/api/v1/objects/{}", sc.visitor)).await;
    close(f(&o["first_t"]), T0 + 20.0, "first seen unchanged");
    close(f(&o["last_t"]), T0 + 40.0, "last seen unchanged");
    assert_eq!(o["bindings"].as_array().unwrap().len(), 1);
    assert_eq!(app.state.objects.last_t(&sc.site).await.unwrap(), Some((t_of(HZ * SECONDS - 1) * 1e6).round() as i64));
}
on_both_backends!(rewrites_are_idempotent, rewrites_are_idempotent);

/// Positions of a site stored, over every object.
async fn position_count(app: &TestApp, site: &str) -> i64 {
    sqlx::query_scalar("SELECT COUNT(*) FROM positions WHERE site_id = $1").bind(site).fetch_one(app.state.db.pool()).await.unwrap()
}

/// `step`'s objects with their position, velocity and covariance moved, as a smoother revises them.
fn smoothed(step: &FusedStep, dx: f64) -> Arc<FusedStep> {
    let mut s = step.clone();
    for o in &mut s.objects {
        o.position[0] += dx;
        o.wgs84 = wgs84(o.position);
        o.velocity[1] += 0.25;
        o.covariance[0][0] *= 0.5;
    }
    Arc::new(s)
}

async fn revisions_change_only_stored_rows(app: &TestApp) {
    let sc = stored_scenario(app, "revisions").await;
    let before = position_count(app, &sc.site).await;
    let page = get(app, &format!("/api/v1/objects/{}/trajectory?limit=10000", sc.walker)).await;
    assert!(page["points"].as_array().unwrap().iter().all(|p| p["smoothed"] == false), "live steps are stored as filtered");

    // Step 10 revised twice (a pause, then final), and delivered again: the last one stays.
    let first = smoothed(&sc.steps[10], 0.3);
    let last = smoothed(&sc.steps[10], 0.5);
    for r in [&first, &last, &last] {
        app.state.objects.revise(r.clone()).await.unwrap();
    }
    // A revision naming an object and a time that were never stored.
    let mut ghost = (*smoothed(&sc.steps[11], 0.5)).clone();
    ghost.objects[0].id = "obj_ghost".into();
    app.state.objects.revise(Arc::new(ghost)).await.unwrap();
    app.state.objects.revise(Arc::new(FusedStep { t: T0 + 1000.0, ..(*last).clone() })).await.unwrap();
    app.state.objects.flush().await.unwrap();
    assert_eq!(position_count(app, &sc.site).await, before, "a revision creates no row");
    let (s, _) = app.json(request("GET", "/api/v1/objects/obj_ghost")).await;
    assert_eq!(s, 404, "nor an object");
    let page = get(app, &format!("/api/v1/objects/{}/trajectory?limit=10000", sc.walker)).await;
    let points = page["points"].as_array().unwrap();
    assert_eq!(points.len(), HZ * SECONDS);
    let want = last.objects.iter().find(|o| o.id == sc.walker).unwrap();
    let p = &points[10];
    assert_eq!(p["smoothed"], true);
    for k in 0..3 {
        close(f(&p["position"][k]), want.position[k], "revised position");
        close(f(&p["velocity"][k]), want.velocity[k], "revised velocity");
        for j in 0..3 {
            close(f(&p["covariance"][k][j]), want.covariance[k][j], "revised covariance");
        }
    }
    close(f(&p["wgs84"]["lon"]), want.wgs84[1], "revised WGS84");
    assert_eq!((p["method"].as_str(), p["predicted"].as_bool()), (Some(want.method.as_str()), Some(want.predicted)), "the flags stay the step's");
    assert_eq!(points[11]["smoothed"], false);
    check_point(&sc, &sc.walker, &points[11]);
    let geo = get(app, &format!("/api/v1/objects/{}/trajectory?limit=10000&format=geojson", sc.walker)).await;
    let flags: Vec<bool> = geo["properties"]["smoothed"].as_array().unwrap().iter().map(|v| v.as_bool().unwrap()).collect();
    assert_eq!(flags.iter().filter(|b| **b).count(), 1);
    assert!(flags[10]);
    let mf = get(app, &format!("/api/v1/objects/{}/trajectory?limit=10000&format=mfjson", sc.walker)).await;
    assert_eq!(mf["temporalProperties"][0]["smoothed"]["values"][10], "true");
    assert_eq!(mf["temporalProperties"][0]["smoothed"]["values"][11], "false");

    // A step and its revision in one batch: the row is inserted, then revised.
    let next = Arc::new(FusedStep { t: t_of(HZ * SECONDS), ..(*sc.steps[HZ * SECONDS - 1]).clone() });
    app.state.objects.write(next.clone()).await.unwrap();
    app.state.objects.revise(smoothed(&next, 0.5)).await.unwrap();
    app.state.objects.flush().await.unwrap();
    let tail = get(app, &format!("/api/v1/objects/{}/trajectory?lastN=1", sc.walker)).await;
    assert_eq!(tail["points"][0]["smoothed"], true);
    close(f(&tail["points"][0]["position"][0]), input(&sc, &sc.walker, HZ * SECONDS - 1).position[0] + 0.5, "revised in the same batch");

    // Rows retention removed stay removed.
    let store = ObjectStore::start(app.state.db.clone(), StoreConfig::default().with_retention(Some(Duration::from_secs(15))).with_retention_interval(Duration::from_secs(3600)));
    assert!(store.run_retention().await.unwrap() > 0);
    let kept = position_count(app, &sc.site).await;
    store.revise(smoothed(&sc.steps[10], 0.7)).await.unwrap();
    store.flush().await.unwrap();
    assert_eq!(position_count(app, &sc.site).await, kept);
    let page = get(app, &format!("/api/v1/objects/{}/trajectory?limit=10000&from={}&to={}", sc.walker, T0, T0 + 10.0)).await;
    assert!(page["points"].as_array().unwrap().is_empty(), "{page}");
}
on_both_backends!(revisions_change_only_stored_rows, revisions_change_only_stored_rows);

async fn retention_deletes_only_old_rows(app: &TestApp) {
    // A second store on the same database, keeping 15 s before each site's newest step.
    let store = ObjectStore::start(
        app.state.db.clone(),
        StoreConfig::default().with_retention(Some(Duration::from_secs(15))).with_retention_interval(Duration::from_secs(3600)),
    );
    let site = new_site(app, "retention").await;
    let sc = scenario(&site);
    for s in &sc.steps {
        store.write(s.clone()).await.unwrap();
    }
    store.flush().await.unwrap();
    // A second site whose clock is far behind keeps its own horizon.
    let keep_site = new_site(app, "retention other").await;
    let keep = scenario(&keep_site);
    for s in keep.steps.iter().take(100) {
        store.write(s.clone()).await.unwrap();
    }
    let deleted = store.run_retention().await.unwrap();
    // Horizon: newest step 59.9 s − 15 s = 44.9 s; the walker and truck lose steps 0…448, the
    // visitor (20–40 s) all of its 201; the other site (0–9.9 s, horizon −5.1 s) nothing.
    assert_eq!(deleted, 2 * 449 + 201);
    for id in [&sc.walker, &sc.truck] {
        let page = get(app, &format!("/api/v1/objects/{id}/trajectory?limit=10000&from={}&to={}", T0 - 100.0, T0 + 100.0)).await;
        let times: Vec<usize> = page["points"].as_array().unwrap().iter().map(|p| step_index(f(&p["t"]))).collect();
        assert_eq!(times, (449..600).collect::<Vec<_>>());
    }
    let (s, _) = app.json(request("GET", &format!("/api/v1/objects/{}", sc.visitor))).await;
    assert_eq!(s, 404, "an object with no positions left is removed");
    let page = get(app, &format!("/api/v1/objects/{}/trajectory?limit=10000", keep.walker)).await;
    assert_eq!(page["points"].as_array().unwrap().len(), 100);
    assert_eq!(store.run_retention().await.unwrap(), 0, "a second pass finds nothing");
}
on_both_backends!(retention_deletes_only_old_rows, retention_deletes_only_old_rows);

async fn bad_queries_are_4xx(app: &TestApp) {
    let sc = stored_scenario(app, "bad queries").await;
    let site = &sc.site;
    let traj = format!("/api/v1/objects/{}/trajectory", sc.walker);
    let cases: Vec<(String, u16)> = vec![
        (format!("/api/v1/sites/{site}/objects"), 400),
        (format!("/api/v1/sites/{site}/objects?from={T0}"), 400),
        (format!("/api/v1/sites/{site}/objects?at={T0}&from={T0}&to={T0}"), 400),
        (format!("/api/v1/sites/{site}/objects?at=yesterday"), 400),
        (format!("/api/v1/sites/{site}/objects?at=NaN"), 400),
        (format!("/api/v1/sites/{site}/objects?at={T0}&max_age=-1"), 422),
        (format!("/api/v1/sites/{site}/objects?at={T0}&bbox=1,2,3"), 400),
        (format!("/api/v1/sites/{site}/objects?at={T0}&bbox=5,5,1,1"), 422),
        (format!("/api/v1/sites/{site}/objects?at={T0}&class=,"), 400),
        (format!("/api/v1/sites/{site}/objects?at={T0}&limit=0"), 422),
        (format!("/api/v1/sites/{site}/objects?at={T0}&limit=abc"), 400),
        (format!("/api/v1/sites/{site}/objects?at={T0}&cursor=zzzz"), 400),
        (format!("/api/v1/sites/{site}/objects?at={T0}&colour=red"), 400),
        (format!("/api/v1/sites/{site}/objects?from={}&to={T0}", T0 + 1.0), 422),
        (format!("/api/v1/sites/site_nope/objects?at={T0}"), 404),
        ("/api/v1/objects/obj_nope".to_string(), 404),
        ("/api/v1/objects/obj_nope/trajectory".to_string(), 404),
        (format!("{traj}?format=kml"), 400),
        (format!("{traj}?from=soon"), 400),
        (format!("{traj}?from={}&to={T0}", T0 + 5.0), 422),
        (format!("{traj}?lastN=0"), 422),
        (format!("{traj}?lastN=5&from={T0}"), 400),
        (format!("{traj}?lastN=5&max_points=10"), 400),
        (format!("{traj}?max_points=1"), 422),
        (format!("{traj}?limit=10001"), 422),
        (format!("{traj}?cursor=6f6f"), 400),
        (format!("{traj}?cursor={}", "74".to_string() + &sitetwin::ids::to_hex(b"x")), 400),
    ];
    for (uri, want) in cases {
        let (s, v) = app.json(request("GET", &uri)).await;
        assert_eq!(s.as_u16(), want, "{uri}: {v}");
    }
    // A cursor from the listing does not fit the trajectory, and vice versa.
    let page = get(app, &format!("/api/v1/sites/{site}/objects?at={}&limit=1", T0 + 30.0)).await;
    let c = page["next_cursor"].as_str().unwrap();
    let (s, _) = app.json(request("GET", &format!("{traj}?cursor={c}"))).await;
    assert_eq!(s, 400);

    // Steps that cannot be stored are refused at the door; the store carries on.
    let mut bad = (*sc.steps[0]).clone();
    bad.objects[0].position[0] = f64::NAN;
    assert!(matches!(app.state.objects.write(Arc::new(bad)).await, Err(StoreError::InvalidStep(_))));
    let mut bad = (*sc.steps[0]).clone();
    bad.t = f64::INFINITY;
    assert!(matches!(app.state.objects.write(Arc::new(bad)).await, Err(StoreError::InvalidStep(_))));
    // A step for a site that does not exist is dropped alone; its batch-mates are stored.
    let ghost = Arc::new(FusedStep { site_id: "site_ghost".into(), t: T0 + 100.0, map_version: None, objects: sc.steps[0].objects.iter().map(|o| FusedPosition { id: "obj_ghost".into(), ..o.clone() }).collect() });
    let late = Arc::new(FusedStep { t: T0 + 100.0, ..(*sc.steps[0]).clone() });
    app.state.objects.write(ghost).await.unwrap();
    app.state.objects.write(late).await.unwrap();
    app.state.objects.flush().await.unwrap();
    let (s, _) = app.json(request("GET", "/api/v1/objects/obj_ghost")).await;
    assert_eq!(s, 404);
    let last = get(app, &format!("{traj}?lastN=1")).await;
    close(f(&last["points"][0]["t"]), T0 + 100.0, "the good step of the batch is stored");
}
on_both_backends!(bad_queries_are_4xx, bad_queries_are_4xx);

async fn deleting_a_site_removes_its_objects(app: &TestApp) {
    let sc = stored_scenario(app, "deleted").await;
    let (s, _) = app.json(request("DELETE", &format!("/api/v1/sites/{}", sc.site))).await;
    assert_eq!(s, 204);
    let (s, _) = app.json(request("GET", &format!("/api/v1/objects/{}", sc.walker))).await;
    assert_eq!(s, 404);
    assert_eq!(app.state.objects.last_t(&sc.site).await.unwrap(), None);
}
on_both_backends!(deleting_a_site_removes_its_objects, deleting_a_site_removes_its_objects);
