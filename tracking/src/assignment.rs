//! Optimal rectangular assignment with a cost limit — the `lap.lapjv(cost, extend_cost=True,
//! cost_limit=L)` that ByteTrack and BoT-SORT call, written as a shortest-augmenting-path
//! (Hungarian / Jonker–Volgenant) solver.
//!
//! Problem solved: choose a one-to-one set of `(row, col)` pairs minimising `Σ (c[row][col] − L)`
//! over the chosen pairs, where only pairs with a finite `c < L` may be chosen. Leaving a row and a
//! column unmatched costs `L` relative to matching them, exactly the cost `lapjv` gives its dummy
//! rows and columns (`L/2` each), so the optimal matchings coincide (up to ties).
//!
//! Implementation: each row gets a private dummy column of cost 0, real entries become `c − L` or
//! forbidden; the resulting `n × (m + n)` problem always has a feasible full row assignment and is
//! solved in `O(n² (m + n))` with row/column potentials. The smaller side is used as rows.

/// A dense row-major cost matrix. Non-finite entries (NaN, ±∞) mean "may not be paired".
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CostMatrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

impl CostMatrix {
    /// A `rows × cols` matrix filled with `value`.
    pub fn filled(rows: usize, cols: usize, value: f64) -> Self {
        CostMatrix {
            rows,
            cols,
            data: vec![value; rows * cols],
        }
    }

    /// From row-major data; `None` when the length is not `rows · cols`.
    pub fn from_vec(rows: usize, cols: usize, data: Vec<f64>) -> Option<Self> {
        (data.len() == rows * cols).then_some(CostMatrix { rows, cols, data })
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Entry `(r, c)`. Panics on out-of-range indices (a programming error, never input-driven).
    pub fn get(&self, r: usize, c: usize) -> f64 {
        self.data[r * self.cols + c]
    }

    /// Sets entry `(r, c)`.
    pub fn set(&mut self, r: usize, c: usize, v: f64) {
        self.data[r * self.cols + c] = v;
    }

    /// Applies `f(r, c, value)` to every entry in place.
    pub fn map_in_place(&mut self, mut f: impl FnMut(usize, usize, f64) -> f64) {
        let cols = self.cols;
        for (k, v) in self.data.iter_mut().enumerate() {
            *v = f(k / cols.max(1), k % cols.max(1), *v);
        }
    }
}

/// The outcome of [`solve`]: matched pairs in increasing row order, and what was left over.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Assignment {
    /// `(row, col)` pairs.
    pub matches: Vec<(usize, usize)>,
    /// Rows without a partner, increasing.
    pub unmatched_rows: Vec<usize>,
    /// Columns without a partner, increasing.
    pub unmatched_cols: Vec<usize>,
}

/// Minimum-cost assignment where only entries with finite cost `< limit` may be paired and each
/// pair gains `limit − cost` (see the module docs). `limit` must be finite.
pub fn solve(cost: &CostMatrix, limit: f64) -> Assignment {
    let (n, m) = (cost.rows, cost.cols);
    let transpose = n > m;
    let (r, c) = if transpose { (m, n) } else { (n, m) };
    let entry = |i: usize, j: usize| -> f64 {
        let v = if transpose {
            cost.get(j, i)
        } else {
            cost.get(i, j)
        };
        if v.is_finite() && v < limit {
            v - limit
        } else {
            f64::INFINITY
        }
    };
    let row_of_col = hungarian(r, c, entry);
    let mut col_of_row = vec![usize::MAX; r];
    for (j, &i) in row_of_col.iter().enumerate().take(c) {
        if i != usize::MAX {
            col_of_row[i] = j;
        }
    }
    let mut matches = Vec::new();
    for (i, &j) in col_of_row.iter().enumerate() {
        if j != usize::MAX {
            matches.push(if transpose { (j, i) } else { (i, j) });
        }
    }
    matches.sort_unstable();
    let mut row_used = vec![false; n];
    let mut col_used = vec![false; m];
    for &(i, j) in &matches {
        row_used[i] = true;
        col_used[j] = true;
    }
    Assignment {
        matches,
        unmatched_rows: (0..n).filter(|&i| !row_used[i]).collect(),
        unmatched_cols: (0..m).filter(|&j| !col_used[j]).collect(),
    }
}

/// Shortest augmenting paths on `r` rows × (`c` real + `r` dummy) columns; `entry(i, j)` gives real
/// costs (∞ = forbidden); dummy column `c + i` costs 0 for row `i` only. Returns, for each real
/// column, its row or `usize::MAX`.
fn hungarian(r: usize, c: usize, entry: impl Fn(usize, usize) -> f64) -> Vec<usize> {
    let total = c + r;
    let cost_at = |i: usize, j: usize| -> f64 {
        if j < c {
            entry(i, j)
        } else if j - c == i {
            0.0
        } else {
            f64::INFINITY
        }
    };
    // 1-based potentials as in the classic formulation; index 0 is the virtual root.
    let mut u = vec![0.0f64; r + 1];
    let mut v = vec![0.0f64; total + 1];
    let mut p = vec![0usize; total + 1]; // p[j] = row (1-based) assigned to column j, 0 = none
    let mut way = vec![0usize; total + 1];
    let mut minv = vec![0.0f64; total + 1];
    let mut used = vec![false; total + 1];
    for i in 1..=r {
        p[0] = i;
        let mut j0 = 0usize;
        minv.iter_mut().for_each(|x| *x = f64::INFINITY);
        used.iter_mut().for_each(|x| *x = false);
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = f64::INFINITY;
            let mut j1 = 0usize;
            for j in 1..=total {
                if used[j] {
                    continue;
                }
                let cur = cost_at(i0 - 1, j - 1) - u[i0] - v[j];
                if cur < minv[j] {
                    minv[j] = cur;
                    way[j] = j0;
                }
                if minv[j] < delta {
                    delta = minv[j];
                    j1 = j;
                }
            }
            if j1 == 0 {
                // Unreachable: the root row's own dummy column is always reachable at finite cost.
                break;
            }
            for j in 0..=total {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    (1..=c)
        .map(|j| if p[j] == 0 { usize::MAX } else { p[j] - 1 })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng, rngs::StdRng};

    /// Best objective `Σ (c − limit)` over all partial one-to-one matchings, by enumeration.
    fn brute(cost: &CostMatrix, limit: f64) -> f64 {
        fn go(i: usize, cost: &CostMatrix, limit: f64, used: &mut Vec<bool>) -> f64 {
            if i == cost.rows() {
                return 0.0;
            }
            let mut best = go(i + 1, cost, limit, used);
            for j in 0..cost.cols() {
                let c = cost.get(i, j);
                if !used[j] && c.is_finite() && c < limit {
                    used[j] = true;
                    best = best.min(c - limit + go(i + 1, cost, limit, used));
                    used[j] = false;
                }
            }
            best
        }
        go(0, cost, limit, &mut vec![false; cost.cols()])
    }

    fn objective(cost: &CostMatrix, limit: f64, a: &Assignment) -> f64 {
        a.matches.iter().map(|&(i, j)| cost.get(i, j) - limit).sum()
    }

    #[test]
    fn matches_brute_force_on_random_rectangular_matrices() {
        let mut rng = StdRng::seed_from_u64(7);
        for trial in 0..3000 {
            let n = rng.random_range(0..=5);
            let m = rng.random_range(0..=5);
            let limit = rng.random_range(0.2..1.2);
            let data = (0..n * m)
                .map(|_| {
                    if rng.random_bool(0.15) {
                        f64::NAN
                    } else {
                        rng.random_range(0.0..1.0)
                    }
                })
                .collect();
            let cost = CostMatrix::from_vec(n, m, data).unwrap();
            let a = solve(&cost, limit);
            let (got, want) = (objective(&cost, limit, &a), brute(&cost, limit));
            assert!(
                (got - want).abs() < 1e-9,
                "trial {trial}: {n}x{m} got {got} want {want}"
            );
            // Structural checks: one-to-one, only allowed pairs, leftovers complete.
            assert_eq!(a.matches.len() + a.unmatched_rows.len(), n);
            assert_eq!(a.matches.len() + a.unmatched_cols.len(), m);
            for &(i, j) in &a.matches {
                assert!(cost.get(i, j) < limit);
            }
        }
    }

    #[test]
    fn costs_at_or_above_the_limit_are_never_matched() {
        let cost = CostMatrix::from_vec(2, 2, vec![0.9, 0.95, 0.85, 0.2]).unwrap();
        let a = solve(&cost, 0.8);
        assert_eq!(a.matches, vec![(1, 1)]);
        assert_eq!(a.unmatched_rows, vec![0]);
        assert_eq!(a.unmatched_cols, vec![0]);
    }

    #[test]
    fn empty_matrices() {
        let a = solve(&CostMatrix::filled(0, 3, 0.0), 1.0);
        assert_eq!(a.unmatched_cols, vec![0, 1, 2]);
        let a = solve(&CostMatrix::filled(2, 0, 0.0), 1.0);
        assert_eq!(a.unmatched_rows, vec![0, 1]);
    }
}
