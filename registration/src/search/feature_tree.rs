//! A k-d tree over 33-bin FPFH descriptors, for nearest-descriptor matching.

use std::num::NonZero;

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::features::FPFH_BINS;

/// An immutable k-d tree in descriptor space.
pub struct FeatureTree {
    tree: Option<ImmutableKdTree<f32, FPFH_BINS>>,
}

impl FeatureTree {
    /// Builds the tree over `features` (one descriptor per point).
    pub fn new(features: &[[f32; FPFH_BINS]]) -> Self {
        if features.is_empty() {
            return FeatureTree { tree: None };
        }
        FeatureTree { tree: ImmutableKdTree::new_from_slice(features).ok() }
    }

    /// Index of the nearest descriptor to `q` and its squared distance.
    #[inline]
    pub fn nearest(&self, q: &[f32; FPFH_BINS]) -> Option<(usize, f32)> {
        let tree = self.tree.as_ref()?;
        let r = tree.query(q).nearest_one::<SquaredEuclidean<f32>>().execute();
        Some((r.item as usize, r.distance))
    }

    /// Indices of the `k` nearest descriptors to `q`, nearest first.
    pub fn knn(&self, q: &[f32; FPFH_BINS], k: usize) -> Vec<usize> {
        let (Some(tree), Some(k)) = (self.tree.as_ref(), NonZero::new(k)) else {
            return Vec::new();
        };
        tree.query(q).nearest_n::<SquaredEuclidean<f32>>(k).execute().into_iter().map(|n| n.item as usize).collect()
    }
}
