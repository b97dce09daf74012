//! Duplicates: one person started twice (two cameras' first sightings did not gate together, e.g.
//! under a calibration bias) shows up as two objects that move together. Two objects merge once
//! they have stayed close for `merge_time` seconds, were both seen lately, and no camera ever saw
//! both in one frame — the last rule is what keeps two workers who walk side by side apart.
//!
//! "Close" is within `merge_distance`, or, up to `merge_max_distance`, within the two positions'
//! uncertainties (`merge_chi2`). A fixed distance cannot serve both ends of a site: a worker 60 m
//! from the only cameras that see him is placed along their grazing rays to a metre, and his two
//! copies sit a metre apart for as long as he is in view; two people in a crowd seen by several
//! cameras close by are placed to centimetres and walk half a metre apart. The time is in seconds,
//! not fusion steps, whose rate grows with the number of cameras. The older id survives; the
//! younger's position updates it and its camera tracks' evidence moves over.

use super::object::Object;
use super::Fusion;

/// Looks for and merges duplicates after a step at `t`.
pub fn merge_duplicates(f: &mut Fusion, t: f64) {
    let cfg = f.config;
    let recent: Vec<usize> = (0..f.objects.len()).filter(|&i| t - f.objects[i].last_seen <= cfg.predicted_after).collect();
    let mut to_merge: Option<(u64, u64)> = None;
    let mut still_close = Vec::new();
    for (a, &i) in recent.iter().enumerate() {
        for &j in &recent[a + 1..] {
            let (oi, oj) = (&f.objects[i], &f.objects[j]);
            // Distance before the hash look-up: almost every pair is far apart.
            let apart = (oi.filter.position() - oj.filter.position()).xy();
            if oi.family != oj.family || apart.norm() > cfg.merge_max_distance || (apart.norm() > cfg.merge_distance && !agree(oi, oj, &apart, cfg.merge_chi2)) {
                continue;
            }
            let key = (oi.id.min(oj.id), oi.id.max(oj.id));
            if f.distinct.contains(&key) {
                continue;
            }
            still_close.push(key);
            let since = *f.close.entry(key).or_insert(t);
            if t - since >= cfg.merge_time && to_merge.is_none() {
                let (keep, drop) = if (oi.first_seen, oi.id) <= (oj.first_seen, oj.id) { (oi.id, oj.id) } else { (oj.id, oi.id) };
                to_merge = Some((keep, drop));
            }
        }
    }
    f.close.retain(|k, _| still_close.contains(k));
    if let Some((keep, drop)) = to_merge {
        merge(f, keep, drop);
    }
}

/// Whether two objects `apart` (ground plane) are the same place within their uncertainties.
fn agree(a: &Object, b: &Object, apart: &nalgebra::Vector2<f64>, chi2: f64) -> bool {
    let s = a.filter.position_covariance().fixed_view::<2, 2>(0, 0) + b.filter.position_covariance().fixed_view::<2, 2>(0, 0);
    s.try_inverse().is_some_and(|inv| (apart.transpose() * inv * apart)[(0, 0)] <= chi2)
}

fn merge(f: &mut Fusion, keep: u64, drop: u64) {
    let Some(di) = f.objects.iter().position(|o| o.id == drop) else { return };
    let gone: Object = f.objects.remove(di);
    let Some(k) = f.objects.iter_mut().find(|o| o.id == keep) else { return };
    k.filter.update(&gone.filter.position(), &gone.filter.position_covariance());
    k.hits += gone.hits;
    k.confirmed |= gone.confirmed;
    k.first_seen = k.first_seen.min(gone.first_seen);
    if gone.last_seen > k.last_seen {
        k.last_seen = gone.last_seen;
        k.last_method = gone.last_method;
    }
    k.last_good = k.last_good.max(gone.last_good);
    for (c, n) in &gone.classes {
        for _ in 0..*n {
            k.saw_class(c);
        }
    }
    for s in gone.recent {
        if !k.recent.iter().any(|r| r.0 == s.0 && r.1 == s.1) {
            k.recent.push(s);
        }
    }
    for r in gone.rays {
        if !k.rays.iter().any(|x| x.camera == r.camera && x.t >= r.t) {
            k.saw_ray(r.camera, r.t, r.ray);
        }
    }
    f.forget(drop, Some(keep));
    f.stats.merged += 1;
}

#[cfg(test)]
mod tests {
    use nalgebra::{Matrix3, Point3, Vector3};

    use super::*;
    use crate::fusion::FusionConfig;

    /// A fusion store holding two objects `apart` metres apart along x, each with standard
    /// deviations `std` (x, y) metres, both just seen.
    fn two_objects(apart: f64, std: (f64, f64)) -> Fusion {
        let mut f = Fusion::new(FusionConfig::default()).unwrap();
        let cov = Matrix3::from_diagonal(&Vector3::new(std.0 * std.0, std.1 * std.1, 0.01));
        for (id, x) in [(1, 40.0), (2, 40.0 + apart)] {
            f.objects.push(Object::new(id, "person", 0.0, &Point3::new(x, 0.0, 0.0), &cov, 0.01));
        }
        f
    }

    fn run(f: &mut Fusion, until: f64) {
        let mut t = 0.0;
        while t <= until + 1e-9 {
            for o in &mut f.objects {
                o.last_seen = t;
            }
            merge_duplicates(f, t);
            t += 0.05;
        }
    }

    #[test]
    fn objects_a_metre_apart_merge_only_when_their_uncertainty_covers_it() {
        // One far worker placed twice along grazing rays: 1 m apart, 0.6 m along-ray std.
        let mut far = two_objects(1.0, (0.6, 0.05));
        run(&mut far, 0.1);
        assert_eq!(far.objects.len(), 2, "too early: {} s of closeness is needed", far.config.merge_time);
        run(&mut far, 0.3);
        assert_eq!(far.objects.len(), 1);
        assert_eq!(far.stats.merged, 1);
        assert_eq!(far.objects[0].id, 1, "the older id survives");
        // Two people placed to 5 cm, a metre apart: two people.
        let mut crowd = two_objects(1.0, (0.05, 0.05));
        run(&mut crowd, 1.0);
        assert_eq!(crowd.objects.len(), 2);
        // Within merge_distance they merge whatever their covariance ...
        let mut near = two_objects(0.3, (0.05, 0.05));
        run(&mut near, 0.3);
        assert_eq!(near.objects.len(), 1);
        // ... unless one camera saw both at once, and never beyond merge_max_distance.
        let mut seen_apart = two_objects(0.3, (0.05, 0.05));
        seen_apart.distinct.insert((1, 2));
        run(&mut seen_apart, 1.0);
        assert_eq!(seen_apart.objects.len(), 2);
        let mut too_far = two_objects(2.0, (3.0, 3.0));
        run(&mut too_far, 1.0);
        assert_eq!(too_far.objects.len(), 2);
    }
}
