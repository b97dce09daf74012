//! Nearest-descriptor matching with Open3D's mutual filter, and the prior's spatial gate.
//!
//! Without a prior: each source point's nearest target descriptor and each target point's nearest
//! source descriptor; a pair is kept when each is the other's choice (the mutual filter of Open3D's
//! `registration_ransac_based_on_feature_matching(mutual_filter=True)`). As Open3D does, when fewer
//! than `min_mutual` pairs survive the filter the one-sided source→target matches are used instead.
//!
//! With a prior, a pair (s, t) where t lies farther from s than the prior lets s move
//! ([`Prior::reach`] plus a margin) cannot be a true match under any admitted transform. Each point
//! then takes, among its `gated_candidates` nearest descriptors, the nearest one inside the gate;
//! the mutual filter is applied to those gated choices. This is where the prior first buys
//! robustness: repeated structure far away (other trees, other windows) never enters RANSAC.

use rayon::prelude::*;

use nalgebra::Point3;

use super::Correspondence;
use crate::features::Fpfh;
use crate::pose::Prior;
use crate::search::{feature_knn, feature_knn_both, feature_nn_both};

/// Matching options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchParams {
    /// Keep only mutual nearest neighbours (default true).
    pub mutual: bool,
    /// Below this many mutual pairs, fall back to one-sided matches (default 30).
    pub min_mutual: usize,
    /// With a prior: how many nearest descriptors each point considers (default 8).
    pub gated_candidates: usize,
    /// With a prior: metres added to the prior's reach (default 0; the pipeline passes 2 × voxel).
    pub gate_margin: f64,
}

impl Default for MatchParams {
    fn default() -> Self {
        MatchParams { mutual: true, min_mutual: 30, gated_candidates: 8, gate_margin: 0.0 }
    }
}

/// The spatial gate of a prior, in the frame where the source has had the initial transform applied.
pub struct Gate<'a> {
    /// The prior.
    pub prior: &'a Prior,
    /// Source points (initial-transform frame).
    pub source: &'a [Point3<f64>],
    /// Target points.
    pub target: &'a [Point3<f64>],
    /// Source centroid (initial-transform frame).
    pub centroid: Point3<f64>,
}

impl Gate<'_> {
    #[inline]
    fn admits(&self, s: usize, t: usize, margin: f64) -> bool {
        let reach = self.prior.reach(&self.source[s], &self.centroid) + margin;
        (self.source[s] - self.target[t]).norm_squared() <= reach * reach
    }
}

/// Matches source descriptors to target descriptors; see the module docs.
pub fn match_features(src: &[Fpfh], dst: &[Fpfh], params: &MatchParams, gate: Option<&Gate<'_>>) -> Vec<Correspondence> {
    if src.is_empty() || dst.is_empty() {
        return Vec::new();
    }
    if gate.is_none() {
        // Ungated: one pass of matrix products gives both directions.
        let (fwd, bwd) = feature_nn_both(src, dst);
        let one_sided: Vec<Correspondence> = fwd.iter().enumerate().filter_map(|(i, j)| j.map(|j| (i, j))).collect();
        if !params.mutual {
            return one_sided;
        }
        let mutual: Vec<Correspondence> = one_sided.iter().copied().filter(|&(i, j)| bwd[j] == Some(i)).collect();
        return if mutual.len() >= params.min_mutual { mutual } else { one_sided };
    }
    let k = params.gated_candidates.max(1);
    let choose = |nn: Vec<Vec<(usize, f32)>>, forward: bool| -> Vec<Option<usize>> {
        nn.into_par_iter()
            .enumerate()
            .map(|(a, cands)| {
                cands.into_iter().map(|(b, _)| b).find(|&b| match gate {
                    None => true,
                    Some(g) if forward => g.admits(a, b, params.gate_margin),
                    Some(g) => g.admits(b, a, params.gate_margin),
                })
            })
            .collect()
    };
    if !params.mutual {
        let fwd = choose(feature_knn(src, dst, k), true);
        return fwd.iter().enumerate().filter_map(|(i, j)| j.map(|j| (i, j))).collect();
    }
    // Both directions' candidates from one pass over the distances.
    let (fwd, bwd) = feature_knn_both(src, dst, k);
    let (fwd, bwd) = (choose(fwd, true), choose(bwd, false));
    let one_sided: Vec<Correspondence> = fwd.iter().enumerate().filter_map(|(i, j)| j.map(|j| (i, j))).collect();
    let mutual: Vec<Correspondence> = one_sided.iter().copied().filter(|&(i, j)| bwd[j] == Some(i)).collect();
    if mutual.len() >= params.min_mutual { mutual } else { one_sided }
}
