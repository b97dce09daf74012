//! Identity metrics (Ristani et al. 2016): the global one-to-one ground-truth ↔ hypothesis mapping
//! that maximises IDTP, the number of frames where mapped ids are within the gate (IoU ≥ threshold
//! in 2D, distance ≤ gate in 3D). This is the optimum py-motmetrics' `id_global_assignment` reaches
//! through its (no+nh)² FP+FN matrix; we solve the equivalent maximum-weight bipartite matching
//! directly.

use std::collections::HashMap;

use super::Frame;
use crate::assignment::{CostMatrix, solve};

/// IDTP of the optimal global id mapping.
pub(crate) fn idtp(frames: &[Frame]) -> u64 {
    let mut gt_ids: HashMap<i64, usize> = HashMap::new();
    let mut hyp_ids: HashMap<i64, usize> = HashMap::new();
    let mut pairs: HashMap<(usize, usize), u64> = HashMap::new();
    for fr in frames {
        for (i, o) in fr.gt.iter().enumerate() {
            let n = gt_ids.len();
            let oi = *gt_ids.entry(*o).or_insert(n);
            for (j, h) in fr.hyp.iter().enumerate() {
                if fr.dist.get(i, j).is_finite() {
                    let n = hyp_ids.len();
                    let hj = *hyp_ids.entry(*h).or_insert(n);
                    *pairs.entry((oi, hj)).or_insert(0) += 1;
                }
            }
        }
    }
    if pairs.is_empty() {
        return 0;
    }
    let mut cost = CostMatrix::filled(gt_ids.len(), hyp_ids.len(), f64::NAN);
    for (&(i, j), &n) in &pairs {
        cost.set(i, j, -(n as f64));
    }
    let a = solve(&cost, 0.0);
    a.matches
        .iter()
        .map(|&(i, j)| pairs.get(&(i, j)).copied().unwrap_or(0))
        .sum()
}
