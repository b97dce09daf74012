//! One camera frame's observations against all objects: costs, gates, one global assignment.
//!
//! The cost of pairing observation `i` with object `j` is the squared Mahalanobis distance of the
//! observation to the object's predicted position under both covariances, plus terms that encode
//! what a single frame cannot show: the camera track's binding (its object is cheaper, others
//! dearer), how long the object has been unseen (fresh objects win ties; a re-entering object must
//! be the best explanation; its gate stops widening after `gate_growth_time`, or every newcomer would
//! inherit the id of someone who left long ago), tentativeness, and appearance when embeddings exist. Pairs outside the
//! χ² gate or the Euclidean gate (which widens at `max_speed` while an object is unseen) are
//! impossible. One camera cannot see one object twice in a frame, so the assignment is one-to-one.

use std::collections::HashMap;

use super::binding::Binding;
use super::object::{Family, Object};
use super::{FusionConfig, Observation};
use crate::assignment::{solve, CostMatrix};

/// Pairs `(observation, object)` indices.
pub fn associate(cfg: &FusionConfig, objects: &[Object], bindings: &HashMap<(usize, u64), Binding>, camera: usize, t: f64, observations: &[&Observation]) -> Vec<(usize, usize)> {
    if observations.is_empty() || objects.is_empty() {
        return Vec::new();
    }
    let limit = cfg.gate_chi2 + 2.0 * cfg.binding_weight + 10.0 * cfg.staleness_cost + 2.0 * cfg.appearance_weight + 10.0;
    let mut cost = CostMatrix::filled(observations.len(), objects.len(), f64::INFINITY);
    for (i, obs) in observations.iter().enumerate() {
        let family = Family::of(&obs.class);
        let bound = bindings.get(&(camera, obs.track)).and_then(|b| b.object);
        for (j, o) in objects.iter().enumerate() {
            if o.family != family {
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
            let Some((d2, _)) = o.filter.gate(&obs.point.position, &obs.point.covariance) else { continue };
            if d2 > cfg.gate_chi2 {
                continue;
            }
            let mut c = d2 + cfg.staleness_cost * unseen.min(10.0);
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
