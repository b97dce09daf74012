//! HOTA (Luiten et al. 2021) exactly as TrackEval computes it: a global alignment score per
//! (gt id, tracker id) from soft IoU co-occurrence, per-frame Hungarian matching on
//! `alignment × IoU`, then for each localisation threshold α ∈ {0.05, 0.10, …, 0.95} the detection
//! (DetA) and association (AssA) accuracies; HOTA(α) = √(DetA·AssA), reported averaged over α.
//! MOT15 needs no distractor preprocessing (TrackEval only drops gt rows marked 0, as we do).

use std::collections::HashMap;

use serde::Serialize;

use super::Frame;
use crate::assignment::{CostMatrix, solve};

/// Number of α thresholds.
const NA: usize = 19;
const EPS: f64 = f64::EPSILON;

fn alpha(a: usize) -> f64 {
    0.05 * (a + 1) as f64
}

/// HOTA counts and scores per α, plus their α-averages.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HotaSummary {
    /// α-averaged HOTA.
    pub hota: f64,
    /// α-averaged detection accuracy.
    pub deta: f64,
    /// α-averaged association accuracy.
    pub assa: f64,
    /// α-averaged localisation accuracy.
    pub loca: f64,
    /// True positives per α.
    pub tp: Vec<u64>,
    /// False negatives per α.
    pub fn_: Vec<u64>,
    /// False positives per α.
    pub fp: Vec<u64>,
    /// AssA per α.
    pub assa_alpha: Vec<f64>,
    /// LocA per α.
    pub loca_alpha: Vec<f64>,
}

impl HotaSummary {
    fn from_parts(
        tp: Vec<u64>,
        fn_: Vec<u64>,
        fp: Vec<u64>,
        assa_alpha: Vec<f64>,
        loca_alpha: Vec<f64>,
    ) -> Self {
        let mut h = 0.0;
        let mut d = 0.0;
        for a in 0..NA {
            let deta = tp[a] as f64 / ((tp[a] + fn_[a] + fp[a]) as f64).max(1.0);
            d += deta;
            h += (deta * assa_alpha[a]).sqrt();
        }
        let n = NA as f64;
        HotaSummary {
            hota: h / n,
            deta: d / n,
            assa: assa_alpha.iter().sum::<f64>() / n,
            loca: loca_alpha.iter().sum::<f64>() / n,
            tp,
            fn_,
            fp,
            assa_alpha,
            loca_alpha,
        }
    }

    /// TrackEval's sequence combination: counts summed, AssA and LocA averaged weighted by TP.
    pub fn combine(parts: &[&HotaSummary]) -> HotaSummary {
        let mut tp = vec![0u64; NA];
        let mut fn_ = vec![0u64; NA];
        let mut fp = vec![0u64; NA];
        let mut assa = vec![0.0; NA];
        let mut loca = vec![0.0; NA];
        for p in parts {
            for a in 0..NA {
                tp[a] += p.tp[a];
                fn_[a] += p.fn_[a];
                fp[a] += p.fp[a];
                assa[a] += p.assa_alpha[a] * p.tp[a] as f64;
                loca[a] += p.loca_alpha[a] * p.tp[a] as f64;
            }
        }
        for a in 0..NA {
            let w = (tp[a] as f64).max(1.0);
            assa[a] /= w;
            loca[a] /= w;
        }
        HotaSummary::from_parts(tp, fn_, fp, assa, loca)
    }
}

fn index(map: &mut HashMap<i64, usize>, id: i64) -> usize {
    let n = map.len();
    *map.entry(id).or_insert(n)
}

/// HOTA of one sequence; `sims[k]` is frame `k`'s gt × hyp similarity (IoU in 2D).
pub(crate) fn hota(frames: &[Frame], sims: &[CostMatrix]) -> HotaSummary {
    let mut gmap = HashMap::new();
    let mut tmap = HashMap::new();
    let ids: Vec<(Vec<usize>, Vec<usize>)> = frames
        .iter()
        .map(|f| {
            (
                f.gt.iter().map(|g| index(&mut gmap, *g)).collect(),
                f.hyp.iter().map(|h| index(&mut tmap, *h)).collect(),
            )
        })
        .collect();
    let (ng, nt) = (gmap.len(), tmap.len());
    // Global alignment from soft co-occurrence.
    let mut potential = vec![0.0f64; ng * nt];
    let mut gcount = vec![0.0f64; ng];
    let mut tcount = vec![0.0f64; nt];
    for (s, (gi, ti)) in sims.iter().zip(&ids) {
        let row: Vec<f64> = (0..s.rows())
            .map(|i| (0..s.cols()).map(|j| s.get(i, j)).sum())
            .collect();
        let col: Vec<f64> = (0..s.cols())
            .map(|j| (0..s.rows()).map(|i| s.get(i, j)).sum())
            .collect();
        for i in 0..s.rows() {
            for j in 0..s.cols() {
                let denom = row[i] + col[j] - s.get(i, j);
                if denom > EPS {
                    potential[gi[i] * nt + ti[j]] += s.get(i, j) / denom;
                }
            }
        }
        gi.iter().for_each(|&g| gcount[g] += 1.0);
        ti.iter().for_each(|&t| tcount[t] += 1.0);
    }
    let align: Vec<f64> = (0..ng * nt)
        .map(|k| {
            let (g, t) = (k / nt.max(1), k % nt.max(1));
            potential[k] / (gcount[g] + tcount[t] - potential[k])
        })
        .collect();
    let mut tp = vec![0u64; NA];
    let mut fn_ = vec![0u64; NA];
    let mut fp = vec![0u64; NA];
    let mut loc = [0.0f64; NA];
    let mut counts: Vec<HashMap<(usize, usize), f64>> = vec![HashMap::new(); NA];
    for (s, (gi, ti)) in sims.iter().zip(&ids) {
        let mut cost = CostMatrix::filled(s.rows(), s.cols(), 0.0);
        cost.map_in_place(|i, j, _| -(align[gi[i] * nt + ti[j]] * s.get(i, j)));
        let m = solve(&cost, 0.0);
        for a in 0..NA {
            let matched: Vec<(usize, usize)> = m
                .matches
                .iter()
                .copied()
                .filter(|&(i, j)| s.get(i, j) >= alpha(a) - EPS)
                .collect();
            let k = matched.len() as u64;
            tp[a] += k;
            fn_[a] += gi.len() as u64 - k;
            fp[a] += ti.len() as u64 - k;
            for &(i, j) in &matched {
                loc[a] += s.get(i, j);
                *counts[a].entry((gi[i], ti[j])).or_insert(0.0) += 1.0;
            }
        }
    }
    let mut assa = vec![0.0; NA];
    let mut loca = vec![0.0; NA];
    for a in 0..NA {
        let mut sum = 0.0;
        for (&(g, t), &c) in &counts[a] {
            sum += c * c / (gcount[g] + tcount[t] - c).max(1.0);
        }
        assa[a] = sum / (tp[a] as f64).max(1.0);
        loca[a] = loc[a].max(1e-10) / (tp[a] as f64).max(1e-10);
    }
    HotaSummary::from_parts(tp, fn_, fp, assa, loca)
}
