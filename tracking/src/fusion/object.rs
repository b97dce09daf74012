//! One fused object: its filter, how sure we are it exists, what observed it lately.

use nalgebra::{Matrix3, Point3, Vector3};

use super::filter::CvFilter;
use super::triangulate::WeightedRay;

/// Classes that may be confused with each other by a detector share a family; observations only
/// associate within a family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Family {
    /// People.
    Person,
    /// Trucks, cars, buses, site equipment.
    Machine,
}

impl Family {
    /// The family of a class name.
    pub fn of(class: &str) -> Family {
        if class == "person" { Family::Person } else { Family::Machine }
    }
}

/// A camera ray that saw the object, kept for triangulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeenRay {
    /// Camera index.
    pub camera: usize,
    /// Time of the observation.
    pub t: f64,
    /// The ray.
    pub ray: WeightedRay,
}

/// One fused object.
#[derive(Debug, Clone)]
pub struct Object {
    /// Global id.
    pub id: u64,
    /// Family its observations belong to.
    pub family: Family,
    /// Observation count per class name (the object's class is the most frequent).
    pub classes: Vec<(String, u32)>,
    /// State.
    pub filter: CvFilter,
    /// Observations fused so far.
    pub hits: u32,
    /// Shown to users (enough observations).
    pub confirmed: bool,
    /// First and last observation times.
    pub first_seen: f64,
    /// Time of the last update.
    pub last_seen: f64,
    /// Last non-degraded update.
    pub last_good: f64,
    /// Method of the last update.
    pub last_method: &'static str,
    /// `(camera, track, t)` of recent updates.
    pub recent: Vec<(usize, u64, f64)>,
    /// Latest ray per camera.
    pub rays: Vec<SeenRay>,
    /// Appearance (unit vector, EMA), when detections carry embeddings.
    pub appearance: Option<Vec<f32>>,
}

impl Object {
    /// A new tentative object from one observation.
    pub fn new(id: u64, class: &str, t: f64, position: &Point3<f64>, covariance: &Matrix3<f64>, speed_std: f64) -> Object {
        Object {
            id,
            family: Family::of(class),
            classes: vec![(class.to_string(), 1)],
            filter: CvFilter::new(t, position, covariance, speed_std),
            hits: 1,
            confirmed: false,
            first_seen: t,
            last_seen: t,
            last_good: f64::NEG_INFINITY,
            last_method: "",
            recent: Vec::new(),
            rays: Vec::new(),
            appearance: None,
        }
    }

    /// The most frequent class name.
    pub fn class(&self) -> &str {
        self.classes.iter().max_by_key(|c| c.1).map(|c| c.0.as_str()).unwrap_or("person")
    }

    /// Counts one more observation of `class`.
    pub fn saw_class(&mut self, class: &str) {
        match self.classes.iter_mut().find(|c| c.0 == class) {
            Some(c) => c.1 += 1,
            None => self.classes.push((class.to_string(), 1)),
        }
    }

    /// Mixes an embedding into the appearance (EMA, renormalised).
    pub fn saw_appearance(&mut self, e: &[f32], keep: f32) {
        let norm = |v: &mut Vec<f32>| {
            let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
            if n > 0.0 && n.is_finite() {
                v.iter_mut().for_each(|x| *x /= n);
                true
            } else {
                false
            }
        };
        let mut next = match &self.appearance {
            Some(a) if a.len() == e.len() => a.iter().zip(e).map(|(a, b)| keep * a + (1.0 - keep) * b).collect(),
            _ => e.to_vec(),
        };
        if norm(&mut next) {
            self.appearance = Some(next);
        }
    }

    /// Cosine distance of an embedding to the appearance, when both exist.
    pub fn appearance_distance(&self, e: &[f32]) -> Option<f64> {
        let a = self.appearance.as_ref().filter(|a| a.len() == e.len())?;
        let n = e.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
        (n > 0.0).then(|| 1.0 - a.iter().zip(e).map(|(a, b)| *a as f64 * *b as f64).sum::<f64>() / n)
    }

    /// Remembers the latest ray of a camera.
    pub fn saw_ray(&mut self, camera: usize, t: f64, ray: WeightedRay) {
        self.rays.retain(|r| r.camera != camera);
        self.rays.push(SeenRay { camera, t, ray });
    }

    /// Rays of distinct cameras within `window` of `t`, moved to time `t` with the object's velocity.
    pub fn rays_at(&self, t: f64, window: f64, velocity: &Vector3<f64>) -> Vec<WeightedRay> {
        self.rays
            .iter()
            .filter(|r| (r.t - t).abs() <= window)
            .map(|r| WeightedRay { origin: r.ray.origin + velocity * (t - r.t), ..r.ray })
            .collect()
    }
}
