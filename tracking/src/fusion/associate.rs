//! One camera frame's observations against all objects: costs, gates, one global assignment.
//!
//! The cost of pairing observation `i` with object `j` is the squared Mahalanobis distance of the
//! observation to the object's predicted position under both covariances (at low frame rates plus
//! the log-determinant that makes it a negative log-likelihood: see
//! [`FusionConfig::uncertainty_cost`]), plus terms that encode
//! what a single frame cannot show: the camera track's binding (its object is cheaper, others
//! dearer), how long the object has been unseen (fresh objects win ties; a re-entering object must
//! be the best explanation; its gate stops widening after `gate_growth_time`, or every newcomer would
//! inherit the id of someone who left long ago), tentativeness, and appearance when embeddings exist. Pairs outside the
//! χ² gate or the Euclidean gate (which widens at `max_speed` while an object is unseen) are
//! impossible, and a pairing dearer than [`FusionConfig::new_object_cost`] loses to starting a new
//! object. One camera cannot see one object twice in a frame, so the assignment is one-to-one.

use std::collections::HashMap;

use super::binding::Binding;
use super::filter;
use super::object::{Family, Object};
use super::{FusionConfig, Observation};
use crate::assignment::{solve, CostMatrix};

/// Largest `ln det S − ln det R` counted: an object e³⁰ times as uncertain as the observation is
/// no likelier a match for being more so.
const MAX_SPREAD: f64 = 30.0;

/// Pairs `(observation, object)` indices.
pub fn associate(cfg: &FusionConfig, objects: &[Object], bindings: &HashMap<(usize, u64), Binding>, camera: usize, t: f64, observations: &[&Observation]) -> Vec<(usize, usize)> {
    associate_among(cfg, objects, bindings, camera, t, observations, |_| true)
}

/// [`associate`] with only the objects `eligible` says yes to (by index) as candidates.
pub fn associate_among(
    cfg: &FusionConfig,
    objects: &[Object],
    bindings: &HashMap<(usize, u64), Binding>,
    camera: usize,
    t: f64,
    observations: &[&Observation],
    eligible: impl Fn(usize) -> bool,
) -> Vec<(usize, usize)> {
    if observations.is_empty() || objects.is_empty() {
        return Vec::new();
    }
    let limit = cfg.gate_chi2 + 2.0 * cfg.binding_weight + 10.0 * cfg.staleness_cost + 2.0 * cfg.appearance_weight + MAX_SPREAD * cfg.uncertainty_cost + 10.0;
    // The assignment leaves an observation unpaired (a new object) rather than pay more than this.
    let limit = if cfg.new_object_cost > 0.0 { limit.min(cfg.new_object_cost) } else { limit };
    let mut cost = CostMatrix::filled(observations.len(), objects.len(), f64::INFINITY);
    for (i, obs) in observations.iter().enumerate() {
        let family = Family::of(&obs.class);
        let bound = bindings.get(&(camera, obs.track)).and_then(|b| b.object);
        let ln_det_r = if cfg.uncertainty_cost > 0.0 { obs.point.covariance.cholesky().map(|c| filter::ln_det(&c)) } else { None };
        for (j, o) in objects.iter().enumerate() {
            if o.family != family || !eligible(j) {
                continue;
            }
            // The Euclidean gate first: it is a subtraction where the χ² gate is a Cholesky
            // factorisation, and on a site with many cameras most pairs are metres apart.
            let unseen = (t - o.last_seen).max(0.0);
            let base = if family == Family::Person { cfg.person_gate } else { cfg.machine_gate };
            let gate_m = base + cfg.max_speed * (unseen - cfg.coast_after).clamp(0.0, cfg.gate_growth_time);
            let apart = (obs.point.position - o.filter.position()).xy().norm();
            if apart > gate_m {
                continue;
            }
            let Some((d2, ln_det_s)) = o.filter.gate(&obs.point.position, &obs.point.covariance) else { continue };
            if d2 > cfg.gate_chi2 {
                continue;
            }
            // S = P + R ≥ R, so the spread is ≥ 0 but for rounding; capped like the other terms so
            // the limit below bounds every admissible cost.
            let spread = ln_det_r.map_or(0.0, |r| (ln_det_s - r).clamp(0.0, MAX_SPREAD));
            let mut c = d2 + cfg.uncertainty_cost * spread + cfg.staleness_cost * unseen.min(10.0);
            match bound {
                Some(b) if b == o.id => c -= cfg.binding_weight,
                Some(b) if objects.iter().any(|x| x.id == b) => c += cfg.binding_weight,
                _ => {}
            }
            if !o.confirmed {
                c += 2.0;
            }
            if let Some(d) = obs.embedding.as_deref().and_then(|e| o.appearance_distance(e)) {
                c += cfg.appearance_weight * d.clamp(0.0, 2.0);
            }
            cost.set(i, j, c);
        }
    }
    solve(&cost, limit).matches
}

#[cfg(test)]
mod tests {
    use nalgebra::{Matrix3, Point3, Vector3};

    use super::*;
    use crate::fusion::tests::obs;

    fn object(id: u64, x: f64, var: f64) -> Object {
        let mut o = Object::new(id, "person", 1.0, &Point3::new(x, 0.0, 0.0), &Matrix3::from_diagonal(&Vector3::new(var, var, 0.04 * var)), 1.5);
        o.confirmed = true;
        o.last_seen = 1.0;
        o
    }

    #[test]
    fn the_likelihood_cost_does_not_let_a_wide_prediction_win_on_its_width() {
        // An observation 0.3 m from a tight object and 0.8 m from one whose prediction has spread to
        // 0.7 m: the wide one is nearer in Mahalanobis terms (d² 1.25 against 4.5), the tight one
        // far likelier (its ln det S is 9.4 lower).
        let objects = [object(1, 0.5, 0.01), object(2, -0.6, 0.5)];
        let o = obs(0, 7, 0.2, 0.0);
        let base = FusionConfig { uncertainty_cost: 0.0, ..FusionConfig::default() };
        assert_eq!(associate(&base, &objects, &HashMap::new(), 0, 1.0, &[&o]), vec![(0, 1)]);
        let likelihood = FusionConfig { uncertainty_cost: 1.0, ..base };
        assert_eq!(associate(&likelihood, &objects, &HashMap::new(), 0, 1.0, &[&o]), vec![(0, 0)]);
    }

    #[test]
    fn a_newcomer_near_where_someone_left_long_ago_starts_a_new_object_when_births_have_a_cost() {
        // Someone left 1.6 m from here 4 s ago: their prediction has spread to ~1.2 m, so a newcomer
        // is inside both gates (d² ≈ 1.8), but the pairing’s whole cost (likelihood spread ≈ 13.6, and
        // 4 s of staleness) is above the χ² gate.
        let mut gone = object(1, 1.6, 1.44);
        gone.last_seen = -3.0;
        let newcomer = obs(0, 9, 0.0, 0.0);
        let cfg = FusionConfig { uncertainty_cost: 1.0, ..FusionConfig::default() };
        assert_eq!(associate(&cfg, &[gone.clone()], &HashMap::new(), 0, 1.0, &[&newcomer]), vec![(0, 0)], "no cost of a birth: the old id is taken");
        let priced = FusionConfig { new_object_cost: cfg.gate_chi2, ..cfg };
        assert!(associate(&priced, &[gone], &HashMap::new(), 0, 1.0, &[&newcomer]).is_empty());
        // Where the person was expected, the same object still takes them.
        let mut near = object(1, 0.1, 0.02);
        near.last_seen = 0.5;
        assert_eq!(associate(&priced, &[near], &HashMap::new(), 0, 1.0, &[&newcomer]), vec![(0, 0)]);
    }

    #[test]
    fn low_frame_rates_get_the_likelihood_cost_and_no_longer_coasting() {
        let (video, low) = (FusionConfig::default().for_frame_period(0.1), FusionConfig::default().for_frame_period(0.5));
        assert_eq!((video.uncertainty_cost, low.uncertainty_cost), (0.0, 1.0));
        assert_eq!((video.new_object_cost, low.new_object_cost), (0.0, low.gate_chi2));
        assert_eq!((video.report_coast, low.report_coast), (0.4, 0.4), "an object every camera missed at the next instant is not reported");
        assert!(FusionConfig::from_toml_over("uncertainty_cost = -1.0\n", &FusionConfig::default()).is_err());
    }
}
