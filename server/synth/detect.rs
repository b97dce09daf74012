//! The detector simulator: what a person/vehicle detector with a pose head would output for each
//! camera frame, decided by projection and ray casts against the true scene.
//!
//! Per camera frame (captured at true time `k / fps + phase`, stamped with the camera's clock
//! offset added):
//! 1. Each worker's 18 body points (COCO-17 + head top) are projected; a point is *visible* when it
//!    is inside the image and the segment from the camera to it is clear of the scene (terrain,
//!    structures, machines at that time) and of every other worker's body capsule.
//! 2. A worker with ≥ 5 visible points and a box ≥ 10 px tall is detectable. The box bounds the
//!    visible points (so an occluder or the image border cuts it, as a real detector's visible-box
//!    does), widened by 12 % of its height on each side, clipped to the image.
//! 3. Misses: each detectable worker is dropped with probability `miss_rate`.
//! 4. Noise: each box corner coordinate gets Gaussian jitter σ = `box_jitter` × box height; each
//!    in-image keypoint σ = `keypoint_px`, confidence U(0.6, 0.98) when visible, U(0.05, 0.3) when
//!    occluded; keypoints outside the image are `[0, 0, 0]` (COCO's unlabelled convention).
//! 5. Machines are detected as `truck` / `equipment` boxes (no keypoints) when ≥ 3 of 9 sample
//!    points are in view and unoccluded by static structures, with the same miss rate and jitter.
//! 6. False positives: Poisson(`fp_per_frame`) person boxes at random places and sizes, with
//!    low-confidence keypoints.

use rand::Rng;
use rayon::prelude::*;
use nalgebra::{Point3, Vector2};
use serde::Serialize;

use super::body::{self, keypoints};
use super::cctv::CctvCamera;
use super::movers::Worker;
use super::rng::{normal, poisson, stream, uniform};
use super::scene::Scene;
use super::NoiseConfig;

/// One detection as written to `detections.jsonl`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Detection {
    /// `[x1, y1, x2, y2]`, pixels.
    pub bbox: [f64; 4],
    /// Confidence.
    pub score: f64,
    /// COCO class name or `equipment`.
    pub class: &'static str,
    /// COCO-17 `[u, v, conf]`, persons only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub keypoints: Option<Vec<[f64; 3]>>,
}

/// One camera frame.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FrameRecord {
    /// Camera id.
    pub camera: String,
    /// Frame number (0-based).
    pub frame: u64,
    /// Timestamp on the camera's clock, seconds.
    pub t: f64,
    /// Detections.
    pub detections: Vec<Detection>,
    /// True capture time (site clock) — written only to `detections_truth.jsonl`.
    #[serde(skip)]
    pub t_true: f64,
    /// True object id per detection (`None` for false positives) — `detections_truth.jsonl` only.
    #[serde(skip)]
    pub truth: Vec<Option<String>>,
}

/// Counts per camera.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct CameraStats {
    /// Camera id.
    pub camera: String,
    /// Worker-frames with the foot point inside the image.
    pub foot_in_image: u64,
    /// … of which the foot point is also unoccluded.
    pub foot_visible: u64,
    /// Worker-frames with at least one body point in the image.
    pub person_in_view: u64,
    /// Worker-frames detectable (enough visible points).
    pub person_detectable: u64,
    /// True-positive person detections written.
    pub person_detections: u64,
    /// Machine detections written.
    pub machine_detections: u64,
    /// False positives written.
    pub false_positives: u64,
    /// Clock offset of the camera, seconds.
    pub clock_offset: f64,
    /// Capture phase after the site clock's frame tick, seconds.
    pub phase: f64,
}

fn round(v: f64, k: f64) -> f64 {
    (v * k).round() / k
}

fn clip_box(b: [f64; 4], w: f64, h: f64) -> [f64; 4] {
    [b[0].clamp(-0.5, w - 0.5), b[1].clamp(-0.5, h - 0.5), b[2].clamp(-0.5, w - 0.5), b[3].clamp(-0.5, h - 0.5)]
}

/// Simulates every camera's detections. Returns frames sorted by stamped time (then camera), and
/// per-camera statistics.
pub fn simulate(scene: &Scene, cams: &[CctvCamera], workers: &[Worker], frames: u64, fps: f64, noise: &NoiseConfig, seed: u64) -> (Vec<FrameRecord>, Vec<CameraStats>) {
    let per_cam: Vec<(Vec<FrameRecord>, CameraStats)> = cams
        .par_iter()
        .enumerate()
        .map(|(ci, cam)| {
            let mut rng = stream(seed, 6, ci as u64);
            let phase = uniform(&mut rng, 0.0, 1.0 / fps);
            let offset = uniform(&mut rng, -noise.clock_offset_max, noise.clock_offset_max);
            let mut stats = CameraStats { camera: cam.record.id.clone(), clock_offset: offset, phase, ..Default::default() };
            let recs = (0..frames).map(|k| frame(scene, cam, ci, workers, k, k as f64 / fps + phase, offset, noise, seed, &mut stats)).collect();
            (recs, stats)
        })
        .collect();
    let mut all = Vec::new();
    let mut stats = Vec::new();
    for (r, s) in per_cam {
        all.extend(r);
        stats.push(s);
    }
    let order: std::collections::HashMap<String, usize> = cams.iter().enumerate().map(|(i, c)| (c.record.id.clone(), i)).collect();
    all.sort_by(|a, b| a.t.total_cmp(&b.t).then(order[&a.camera].cmp(&order[&b.camera])));
    (all, stats)
}

#[allow(clippy::too_many_arguments)]
fn frame(scene: &Scene, cam: &CctvCamera, ci: usize, workers: &[Worker], k: u64, t: f64, offset: f64, noise: &NoiseConfig, seed: u64, stats: &mut CameraStats) -> FrameRecord {
    let mut rng = stream(seed, 100 + ci as u64, k);
    let c = &cam.camera;
    let (w, h) = (c.width as f64, c.height as f64);
    let centre = c.centre();
    let o = [centre.x, centre.y, centre.z];
    let states: Vec<_> = workers.iter().map(|wk| wk.state(scene, t)).collect();
    let mut dets = Vec::new();
    let mut truth = Vec::new();
    for (wi, wk) in workers.iter().enumerate() {
        let kp = keypoints(&states[wi], wk.height, t);
        let mut px = [None; 18];
        let mut vis = [false; 18];
        let mut any_in = false;
        for (j, p) in kp.iter().enumerate() {
            let Some(q) = c.project(&Point3::from(*p)) else { continue };
            if !c.in_image(&q) {
                continue;
            }
            px[j] = Some(q);
            any_in = true;
            let clear = scene.clear(o, *p, t, 0.15)
                && !workers.iter().enumerate().any(|(oi, other)| oi != wi && body::blocks(states[oi].foot, other.height, o, *p, 0.3));
            vis[j] = clear;
        }
        // The foot point statistics use the ankle midpoint (= the true foot point).
        let foot = states[wi].foot;
        if let Some(q) = c.project(&Point3::from(foot)) {
            if c.in_image(&q) {
                stats.foot_in_image += 1;
                if vis[15] && vis[16] {
                    stats.foot_visible += 1;
                }
            }
        }
        if !any_in {
            continue;
        }
        stats.person_in_view += 1;
        let visible: Vec<Vector2<f64>> = (0..18).filter(|&j| vis[j]).filter_map(|j| px[j]).collect();
        if visible.len() < 5 {
            continue;
        }
        let (mut x1, mut y1, mut x2, mut y2) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for q in &visible {
            x1 = x1.min(q.x);
            y1 = y1.min(q.y);
            x2 = x2.max(q.x);
            y2 = y2.max(q.y);
        }
        let bh = y2 - y1;
        if bh < 10.0 {
            continue;
        }
        x1 -= 0.12 * bh;
        x2 += 0.12 * bh;
        y1 -= 0.02 * bh;
        stats.person_detectable += 1;
        if rng.random::<f64>() < noise.miss_rate {
            continue;
        }
        let bb = clip_box([x1, y1, x2, y2], w, h);
        let bh = bb[3] - bb[1];
        let mut j = [0.0; 4];
        for v in j.iter_mut() {
            *v = noise.box_jitter * bh * normal(&mut rng);
        }
        let bbox = [bb[0] + j[0], bb[1] + j[1], bb[2] + j[2], bb[3] + j[3]];
        let bbox = [round(bbox[0].min(bbox[2] - 1.0), 100.0), round(bbox[1].min(bbox[3] - 1.0), 100.0), round(bbox[2], 100.0), round(bbox[3], 100.0)];
        let kps: Vec<[f64; 3]> = (0..17)
            .map(|jj| match px[jj] {
                Some(q) => {
                    let conf = if vis[jj] { uniform(&mut rng, 0.6, 0.98) } else { uniform(&mut rng, 0.05, 0.3) };
                    [round(q.x + noise.keypoint_px * normal(&mut rng), 100.0), round(q.y + noise.keypoint_px * normal(&mut rng), 100.0), round(conf, 1000.0)]
                }
                None => [0.0, 0.0, 0.0],
            })
            .collect();
        let score = (0.5 + 0.45 * visible.len() as f64 / 18.0 + 0.05 * normal(&mut rng)).clamp(0.25, 0.99);
        dets.push(Detection { bbox, score: round(score, 1000.0), class: "person", keypoints: Some(kps) });
        truth.push(Some(wk.id.clone()));
        stats.person_detections += 1;
    }
    for m in &scene.machines {
        let pose = scene.machine_pose(m, t);
        let (lo, hi) = m.local_bounds;
        let mut pts = Vec::new();
        for s in 0..9 {
            let f = |i: usize, bit: usize| if s == 8 { 0.5 * (lo[i] + hi[i]) } else if (s >> bit) & 1 == 1 { lo[i] + 0.9 * (hi[i] - lo[i]) } else { lo[i] + 0.1 * (hi[i] - lo[i]) };
            let lp = parry3d::math::Vector::new(f(0, 0) as f32, f(1, 1) as f32, f(2, 2) as f32);
            let wp = pose.transform_point(lp);
            pts.push([wp.x as f64, wp.y as f64, wp.z as f64]);
        }
        let mut seen = 0;
        let (mut x1, mut y1, mut x2, mut y2) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for (si, p) in pts.iter().enumerate() {
            let Some(q) = c.project(&Point3::from(*p)) else { continue };
            if si < 8 {
                x1 = x1.min(q.x);
                y1 = y1.min(q.y);
                x2 = x2.max(q.x);
                y2 = y2.max(q.y);
            }
            if c.in_image(&q) && scene.clear_static(o, *p, 1.0) {
                seen += 1;
            }
        }
        if seen < 3 || !x1.is_finite() {
            continue;
        }
        let bb = clip_box([x1, y1, x2, y2], w, h);
        let bh = bb[3] - bb[1];
        if bh < 8.0 || rng.random::<f64>() < noise.miss_rate {
            continue;
        }
        let mut bbox = bb;
        for v in bbox.iter_mut() {
            *v = round(*v + noise.box_jitter * bh * normal(&mut rng), 100.0);
        }
        let score = round(uniform(&mut rng, 0.6, 0.95), 1000.0);
        dets.push(Detection { bbox, score, class: m.class, keypoints: None });
        truth.push(Some(m.id.clone()));
        stats.machine_detections += 1;
    }
    for _ in 0..poisson(&mut rng, noise.fp_per_frame) {
        let bh = uniform(&mut rng, 25.0, 110.0);
        let bw = 0.4 * bh;
        let x = uniform(&mut rng, 0.0, (w - bw).max(1.0));
        let y = uniform(&mut rng, 0.0, (h - bh).max(1.0));
        let kps = (0..17).map(|_| [round(x + uniform(&mut rng, 0.0, bw), 100.0), round(y + uniform(&mut rng, 0.0, bh), 100.0), round(uniform(&mut rng, 0.0, 0.4), 1000.0)]).collect();
        dets.push(Detection { bbox: [round(x, 100.0), round(y, 100.0), round(x + bw, 100.0), round(y + bh, 100.0)], score: round(uniform(&mut rng, 0.3, 0.6), 1000.0), class: "person", keypoints: Some(kps) });
        truth.push(None);
        stats.false_positives += 1;
    }
    FrameRecord { camera: cam.record.id.clone(), frame: k, t: round(t + offset, 1e6), detections: dets, t_true: t, truth }
}
