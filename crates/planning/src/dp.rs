//! Dynamic programme over the grid cells (column i = path sample, row j = φz value).
//!
//! # Transition model
//! From column i to column i + 1 the path may move at most `reach[i]` rows: the φz rate bound
//! ω_max times the time between the two columns under the current timing, in grid steps
//! (|Δφz| ≤ ω_max·Δt_i). Optionally ([`RateModel`]) each cell also carries the interval of φ̇z
//! in which every joint's |q̇| = |J̃x⁻¹·(ẏ, φ̇z)| stays inside (a margin of) its limit at the
//! task velocity ẏ of its column; a transition's rate Δφz/Δt_i must lie in its source cell's
//! interval (± half a row). Excluded cells (h = +∞: a joint outside its position limit, IK
//! failure, a passive joint near its singular configuration, a violation the time scaling
//! cannot cure) are never entered. Acceleration is not a state here; the smoothing bounds it
//! and the sample-by-sample check verifies it.
//!
//! # Objective (lexicographic, suffix-wise)
//! The value of cell (i, j) is the pair (B, C): B = the smallest achievable maximum of h over
//! columns i..n from that cell, C = the smallest integral Σ w·h over those columns among the
//! continuations that achieve it, where every continuation step itself picks the successor
//! with the smallest (B, C) — so **every suffix of the plan minimises its own maximum of h**,
//! then its integral. The start cell (the fixed one, or the best (B, C) of the first column)
//! therefore gets the global minimax value (min over paths of max h), and a bottleneck that
//! cannot be avoided (e.g. one forced early by a fixed start φz) does not license high values
//! after it: the plain "global max, then integral" objective would accept anything up to the
//! bottleneck value there. The integral weight w_i is the trapezoid weight in s (∫h ds).
//! Ties in B are exact (B is always one of the grid's h values); ties in C go to the smaller
//! |Δj|, then to the lower row.

/// A DP problem on a row-major grid `h[i·n_phi + j]`.
#[derive(Clone, Copy, Debug)]
pub struct DpProblem<'a> {
    /// h per cell; +∞ = excluded.
    pub h: &'a [f64],
    /// Rows per column.
    pub n_phi: usize,
    /// Integral weight per column (len = columns).
    pub weights: &'a [f64],
    /// Rows reachable from column i to i + 1 (len = columns − 1).
    pub reach: &'a [usize],
    /// Fixed start row, or None (free start: the best row of the first column).
    pub start: Option<usize>,
    /// Optional per-cell φz-rate interval (rad/s) and the row step (rad) and time per column
    /// step (s): a transition from cell (i, j) to row j' is allowed only if its rate
    /// (j' − j)·step/Δt_i lies in the interval of (i, j) (widened by half a row per Δt_i: the
    /// grid's own resolution; the interval is computed with a margin below the limits for it).
    pub rates: Option<RateModel<'a>>,
}

/// The per-cell rate intervals of [`DpProblem::rates`].
#[derive(Clone, Copy, Debug)]
pub struct RateModel<'a> {
    /// (lo, hi) per cell, rad/s.
    pub bounds: &'a [(f32, f32)],
    /// Row step, rad.
    pub step_rad: f64,
    /// Time between columns i and i + 1, s (len = columns − 1).
    pub dt_s: &'a [f64],
}

/// The optimal row sequence and its figures.
#[derive(Clone, Debug, PartialEq)]
pub struct DpSolution {
    /// Row of each column.
    pub rows: Vec<usize>,
    /// Suffix maximum B at each column along the path (`B[0]` = the path's max h).
    pub suffix_max: Vec<f64>,
    /// Max of h along the path.
    pub max_h: f64,
    /// Σ w_i·h along the path.
    pub integral: f64,
}

/// Solve; None if the grid is malformed or no path avoids every excluded cell.
pub fn solve(p: &DpProblem) -> Option<DpSolution> {
    let n_phi = p.n_phi;
    if n_phi == 0 || p.h.is_empty() || !p.h.len().is_multiple_of(n_phi) {
        return None;
    }
    let n_s = p.h.len() / n_phi;
    if p.weights.len() != n_s || p.reach.len() + 1 != n_s {
        return None;
    }
    if p.start.is_some_and(|j| j >= n_phi) {
        return None;
    }
    let mut b = vec![f64::INFINITY; n_s * n_phi];
    let mut c = vec![f64::INFINITY; n_s * n_phi];
    let mut succ = vec![u32::MAX; n_s * n_phi];
    let last = (n_s - 1) * n_phi;
    for j in 0..n_phi {
        let hv = p.h[last + j];
        if hv.is_finite() {
            b[last + j] = hv;
            c[last + j] = p.weights[n_s - 1] * hv;
        }
    }
    for i in (0..n_s - 1).rev() {
        let k = p.reach[i];
        let (row, next) = (i * n_phi, (i + 1) * n_phi);
        for j in 0..n_phi {
            let hv = p.h[row + j];
            if !hv.is_finite() {
                continue;
            }
            let mut lo = j.saturating_sub(k);
            let mut hi = (j + k).min(n_phi - 1);
            if let Some(rm) = &p.rates {
                let (rlo, rhi) = rm.bounds[row + j];
                if rlo > rhi {
                    continue;
                }
                let dt = rm.dt_s[i];
                let cells = |r: f32| r as f64 * dt / rm.step_rad;
                let a = (cells(rlo) - 0.5).ceil();
                let b = (cells(rhi) + 0.5).floor();
                if b < -(j as f64) || a > (n_phi - 1 - j) as f64 {
                    continue;
                }
                lo = lo.max((j as f64 + a).max(0.0) as usize);
                hi = hi.min((j as f64 + b).min((n_phi - 1) as f64) as usize);
                if lo > hi {
                    continue;
                }
            }
            let mut best: Option<(f64, f64, usize, usize)> = None;
            for jn in lo..=hi {
                let (bb, cc) = (b[next + jn], c[next + jn]);
                if !bb.is_finite() {
                    continue;
                }
                let d = jn.abs_diff(j);
                let better = match best {
                    None => true,
                    Some((b0, c0, d0, _)) => (bb, cc, d) < (b0, c0, d0),
                };
                if better {
                    best = Some((bb, cc, d, jn));
                }
            }
            if let Some((bb, cc, _, jn)) = best {
                b[row + j] = hv.max(bb);
                c[row + j] = p.weights[i] * hv + cc;
                succ[row + j] = jn as u32;
            }
        }
    }
    let j0 = match p.start {
        Some(j) => j,
        None => {
            let mut best: Option<(f64, f64, usize)> = None;
            for j in 0..n_phi {
                if b[j].is_finite() && best.is_none_or(|(b0, c0, _)| (b[j], c[j]) < (b0, c0)) {
                    best = Some((b[j], c[j], j));
                }
            }
            best?.2
        }
    };
    if !b[j0].is_finite() {
        return None;
    }
    let mut rows = Vec::with_capacity(n_s);
    let mut suffix_max = Vec::with_capacity(n_s);
    let mut j = j0;
    let mut max_h = 0.0f64;
    let mut integral = 0.0;
    for i in 0..n_s {
        rows.push(j);
        suffix_max.push(b[i * n_phi + j]);
        let hv = p.h[i * n_phi + j];
        max_h = max_h.max(hv);
        integral += p.weights[i] * hv;
        if i + 1 < n_s {
            j = succ[i * n_phi + j] as usize;
        }
    }
    Some(DpSolution {
        rows,
        suffix_max,
        max_h,
        integral,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn free_start_picks_the_lowest_corridor_and_excluded_cells_are_avoided() {
        // 4 columns × 3 rows; row 1 is best but blocked in column 2.
        let inf = f64::INFINITY;
        let h = [
            5.0, 1.0, 5.0, //
            5.0, 1.0, 4.0, //
            5.0, inf, 3.0, //
            5.0, 1.0, 5.0,
        ];
        let w = [1.0; 4];
        let reach = [1; 3];
        let sol = solve(&DpProblem {
            h: &h,
            n_phi: 3,
            weights: &w,
            reach: &reach,
            start: None,
            rates: None,
        })
        .expect("a path exists");
        assert_eq!(sol.rows, vec![1, 1, 2, 1]);
        assert_eq!(sol.max_h, 3.0);
        assert_eq!(sol.integral, 6.0);
        // With reach 0 no path passes column 2 from row 1: the DP takes row 2 or row 0.
        let sol0 = solve(&DpProblem {
            h: &h,
            n_phi: 3,
            weights: &w,
            reach: &[0; 3],
            start: None,
            rates: None,
        })
        .expect("rows 0 and 2 are open");
        assert_eq!(sol0.max_h, 5.0);
        assert_eq!(sol0.rows, vec![2, 2, 2, 2]);
        // A fully excluded column: no path.
        let mut hb = h;
        hb[6] = inf;
        hb[8] = inf;
        assert!(solve(&DpProblem {
            h: &hb,
            n_phi: 3,
            weights: &w,
            reach: &reach,
            start: None,
            rates: None,
        })
        .is_none());
        // Malformed input.
        assert!(solve(&DpProblem {
            h: &h,
            n_phi: 3,
            weights: &w[..3],
            reach: &reach,
            start: None,
            rates: None,
        })
        .is_none());
        assert!(solve(&DpProblem {
            h: &h,
            n_phi: 3,
            weights: &w,
            reach: &reach,
            start: Some(3),
            rates: None,
        })
        .is_none());
    }
}
