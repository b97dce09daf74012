//! The moments when two or more cameras saw one person's feet, gathered from a fused run for
//! [`crate::calibration::from_people`].
//!
//! Fusion says which camera tracks made up an object at each step (its `sources`); the pipeline's
//! foot log ([`super::FootRecord`]) says where each track's foot pixel was at each of its frames.
//! Cameras do not expose at the same instant (the synthetic site's cameras are up to a frame
//! period apart, real ones too), so each view's pixel is interpolated to the step's time between
//! the two frames around it — a walker moves 0.14 m in a 10 fps frame period, more than the error
//! being corrected. Only clean feet count (ankles or an uncut box bottom on standable ground), only
//! people (a machine's contact point is not one point), and at most one sighting per object per
//! [`MIN_SPACING_S`]: consecutive steps of one walker say the same thing twice.

use std::collections::HashMap;

use super::{FootRecord, Step};
use crate::calibration::from_people::{FootView, SharedSighting};

/// Least time between two sightings of one object, seconds.
pub const MIN_SPACING_S: f64 = 0.5;

/// Sightings from a run's `steps` and its foot log `feet`, at most `max` of them (evenly spread
/// over the run when there are more). `max_gap` bounds the time between the two frames a pixel is
/// interpolated from (about 1.5 frame periods).
pub fn shared_sightings(steps: &[Step], feet: &[FootRecord], max_gap: f64, max: usize) -> Vec<SharedSighting> {
    let mut by_track: HashMap<(usize, u64), Vec<&FootRecord>> = HashMap::new();
    for f in feet {
        by_track.entry((f.camera, f.track)).or_default().push(f);
    }
    for v in by_track.values_mut() {
        v.sort_by(|a, b| a.t.total_cmp(&b.t));
    }
    let mut last: HashMap<u64, f64> = HashMap::new();
    let mut out = Vec::new();
    for step in steps {
        for o in step.objects.iter().filter(|o| o.class == "person" && !o.predicted && !o.degraded) {
            if last.get(&o.id).is_some_and(|&t| step.t - t < MIN_SPACING_S) {
                continue;
            }
            let mut views: Vec<FootView> = Vec::new();
            for &(camera, track) in &o.sources {
                if views.iter().any(|v| v.camera == camera) {
                    continue;
                }
                let Some(records) = by_track.get(&(camera, track)) else { continue };
                if let Some((pixel, std_px)) = interpolate(records, step.t, max_gap) {
                    views.push(FootView { camera, pixel, std_px });
                }
            }
            if views.len() >= 2 {
                last.insert(o.id, step.t);
                out.push(SharedSighting { views, start: [o.position.x, o.position.y] });
            }
        }
    }
    if out.len() > max {
        let stride = out.len() as f64 / max as f64;
        out = (0..max).map(|k| out[(k as f64 * stride) as usize].clone()).collect();
    }
    out
}

/// The foot pixel of a track at `t`, between its two clean frames around `t` at most `max_gap`
/// apart; its std the larger of theirs.
fn interpolate(records: &[&FootRecord], t: f64, max_gap: f64) -> Option<([f64; 2], f64)> {
    let i = records.partition_point(|r| r.t <= t);
    let (a, b) = (records.get(i.checked_sub(1)?)?, records.get(i)?);
    if !(a.clean && b.clean) || b.t - a.t > max_gap || b.t <= a.t {
        return None;
    }
    let w = (t - a.t) / (b.t - a.t);
    let pixel = [a.pixel[0] + w * (b.pixel[0] - a.pixel[0]), a.pixel[1] + w * (b.pixel[1] - a.pixel[1])];
    Some((pixel, a.std_px.max(b.std_px)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fusion::ObjectEstimate;
    use nalgebra::{Matrix3, Point3, Vector3};

    fn person(id: u64, sources: Vec<(usize, u64)>) -> ObjectEstimate {
        ObjectEstimate {
            id,
            class: "person".into(),
            position: Point3::new(1.0, 2.0, 0.0),
            covariance: Matrix3::identity(),
            velocity: Vector3::zeros(),
            method: "raymarch",
            predicted: false,
            degraded: false,
            sources,
        }
    }

    fn foot(camera: usize, track: u64, t: f64, u: f64) -> FootRecord {
        FootRecord { camera, track, t, pixel: [u, 100.0], std_px: 2.0, clean: true }
    }

    #[test]
    fn views_are_interpolated_to_the_step_time_and_one_object_is_sampled_every_half_second() {
        let feet = vec![
            foot(0, 7, 0.00, 10.0),
            foot(0, 7, 0.10, 20.0),
            foot(1, 3, 0.04, 50.0),
            foot(1, 3, 0.14, 70.0),
            foot(0, 7, 0.20, 30.0),
            foot(1, 3, 0.24, 90.0),
        ];
        let steps: Vec<Step> = [0.05, 0.12, 0.19].iter().map(|&t| Step { t, objects: vec![person(1, vec![(0, 7), (1, 3)])] }).collect();
        let s = shared_sightings(&steps, &feet, 0.15, 100);
        assert_eq!(s.len(), 1, "one sighting per half second");
        let v = &s[0].views;
        assert_eq!(v.len(), 2);
        assert!((v[0].pixel[0] - 15.0).abs() < 1e-9 && (v[1].pixel[0] - 52.0).abs() < 1e-9, "{v:?}");
        assert_eq!(s[0].start, [1.0, 2.0]);
    }

    #[test]
    fn one_camera_predicted_or_unclean_objects_make_no_sighting() {
        let mut feet = vec![foot(0, 7, 0.0, 10.0), foot(0, 7, 0.1, 20.0), foot(1, 3, 0.0, 50.0), foot(1, 3, 0.1, 70.0)];
        let single = Step { t: 0.05, objects: vec![person(1, vec![(0, 7)])] };
        let mut predicted = person(2, vec![(0, 7), (1, 3)]);
        predicted.predicted = true;
        let steps = vec![single, Step { t: 0.05, objects: vec![predicted] }];
        assert!(shared_sightings(&steps, &feet, 0.15, 100).is_empty());
        feet[3].clean = false;
        let both = vec![Step { t: 0.05, objects: vec![person(3, vec![(0, 7), (1, 3)])] }];
        assert!(shared_sightings(&both, &feet, 0.15, 100).is_empty());
    }
}
