//! `truth.jsonl`: the true state of every worker and machine at each tick of the site clock
//! (`t = k / fps`), in DESIGN.md's fused-objects format. `position` is the ground contact point
//! (workers: the foot point; machines: the ground under their centre); `covariance` is zero,
//! `method` is `"truth"`, `sources` is empty.

use serde::Serialize;

use super::movers::Worker;
use super::scene::Scene;

/// One true object.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TruthObject {
    /// True id (`w3`, `truck0` …).
    pub id: String,
    /// `person`, `truck` or `equipment`.
    pub class: &'static str,
    /// Ground contact point, site frame.
    pub position: [f64; 3],
    /// Zero.
    pub covariance: [[f64; 3]; 3],
    /// Velocity, m/s.
    pub velocity: [f64; 3],
    /// `"truth"`.
    pub method: &'static str,
    /// false.
    pub predicted: bool,
    /// false.
    pub degraded: bool,
    /// Empty.
    pub sources: Vec<()>,
}

/// One line.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TruthLine {
    /// Site-clock time, seconds.
    pub t: f64,
    /// Every object on site.
    pub objects: Vec<TruthObject>,
}

fn r(v: f64) -> f64 {
    (v * 1e4).round() / 1e4
}

/// The true state at time `t`.
pub fn line(scene: &Scene, workers: &[Worker], t: f64) -> TruthLine {
    let mut objects = Vec::with_capacity(workers.len() + scene.machines.len());
    for w in workers {
        let s = w.state(scene, t);
        objects.push(TruthObject {
            id: w.id.clone(),
            class: "person",
            position: s.foot.map(r),
            covariance: [[0.0; 3]; 3],
            velocity: s.velocity.map(r),
            method: "truth",
            predicted: false,
            degraded: false,
            sources: Vec::new(),
        });
    }
    for m in &scene.machines {
        let (x, y, _) = m.planar_pose(t);
        let (x2, y2, _) = m.planar_pose(t + 0.05);
        let z = scene.terrain.height(x, y).unwrap_or(0.0);
        let z2 = scene.terrain.height(x2, y2).unwrap_or(z);
        objects.push(TruthObject {
            id: m.id.clone(),
            class: m.class,
            position: [r(x), r(y), r(z)],
            covariance: [[0.0; 3]; 3],
            velocity: [r((x2 - x) / 0.05), r((y2 - y) / 0.05), r((z2 - z) / 0.05)],
            method: "truth",
            predicted: false,
            degraded: false,
            sources: Vec::new(),
        });
    }
    TruthLine { t: (t * 1e6).round() / 1e6, objects }
}
