//! From the DP's cell path to a C² reference φz*(t).
//!
//! 1. **Tube.** At column i the smoothed value may lie in [lo_i, hi_i]: the contiguous run of
//!    grid rows around the DP row whose h stays at or below cap_i, at most `max_dev` rows away.
//!    cap_i = (1 + slack)·min(B_i, max of the DP path's h over the columns within the smoothing reach of i)
//!    — the smoothed value at i is a local average of the DP path, so it may use what the path
//!    uses nearby, but never more than the DP's own suffix guarantee B_i.
//! 2. **Smoothing.** `passes` sweeps of the binomial kernel (¼, ½, ¼) over the column sequence,
//!    each followed by the projection onto the tube (a Gaussian of variance passes/2 columns²
//!    where no tube bound is active). Ends: mirrored (zero slope) — the plan starts and ends at
//!    rest — and a fixed start value stays pinned.
//! 3. **Between rounds** ([`keep_unchanged`]): columns whose DP values and tube did not change
//!    within the smoothing's reach (+ 40 columns) keep the previous round's result, so that
//!    the sample check can take their samples over.
//! 4. **C² interpolation.** [`QuinticHermite`] through the smoothed values at the column times,
//!    with knot derivatives from three-point finite differences on the (non-uniform) knots
//!    and φ̇ = φ̈ = 0 at both ends: position, velocity and acceleration are continuous by
//!    construction; φ̈ is bounded by the smoothing (verified per sample by the caller).

use crate::dp::DpSolution;
use crate::grid::CondGrid;

/// Bounds of the tube around the DP path, one (lo, hi) pair in rad per column.
pub fn tube(
    grid: &CondGrid,
    sol: &DpSolution,
    reach_cols: usize,
    max_dev: usize,
    slack: f64,
) -> Vec<(f64, f64)> {
    let n_s = sol.rows.len();
    let n_phi = grid.n_phi();
    let path_h: Vec<f64> = (0..n_s).map(|i| grid.at(i, sol.rows[i])).collect();
    (0..n_s)
        .map(|i| {
            let a = i.saturating_sub(reach_cols);
            let b = (i + reach_cols).min(n_s - 1);
            let local = path_h[a..=b].iter().fold(0.0f64, |m, &v| m.max(v));
            let cap = local.min(sol.suffix_max[i]) * (1.0 + slack);
            let j = sol.rows[i];
            let mut lo = j;
            while lo > 0 && j - (lo - 1) <= max_dev && grid.at(i, lo - 1) <= cap {
                lo -= 1;
            }
            let mut hi = j;
            while hi + 1 < n_phi && hi + 1 - j <= max_dev && grid.at(i, hi + 1) <= cap {
                hi += 1;
            }
            (grid.phi_rad[lo], grid.phi_rad[hi])
        })
        .collect()
}

/// Binomial smoothing with projection onto `bounds`; `pin_start` keeps `x[0]`.
pub fn smooth_in_tube(
    x0: &[f64],
    bounds: &[(f64, f64)],
    passes: usize,
    pin_start: bool,
) -> Vec<f64> {
    let n = x0.len();
    let mut x = x0.to_vec();
    if n < 3 {
        return x;
    }
    let mut y = x.clone();
    for _ in 0..passes {
        for i in 0..n {
            let l = if i == 0 { x[1] } else { x[i - 1] };
            let r = if i + 1 == n { x[n - 2] } else { x[i + 1] };
            let v = 0.25 * l + 0.5 * x[i] + 0.25 * r;
            y[i] = v.clamp(bounds[i].0, bounds[i].1);
        }
        if pin_start {
            y[0] = x0[0];
        }
        std::mem::swap(&mut x, &mut y);
    }
    x
}

/// Curvature fairing: projected gradient descent on E = Σ_i (x_{i−1} − 2x_i + x_{i+1})² (ends
/// mirrored: zero slope) with the projection onto `bounds` after every step; `pin_start` keeps
/// `x[0]`. The binomial smoothing minimises the first differences and so leaves kinks where the
/// tube binds; this removes them (step 1/32: the largest eigenvalue of the gradient's operator
/// is 2·16).
pub fn fair_in_tube(
    x0: &[f64],
    bounds: &[(f64, f64)],
    iterations: usize,
    pin_start: bool,
) -> Vec<f64> {
    let n = x0.len();
    let mut x = x0.to_vec();
    if n < 3 {
        return x;
    }
    let at = |x: &[f64], i: isize| -> f64 {
        let last = n as isize - 1;
        let i = if i < 0 {
            -i
        } else if i > last {
            2 * last - i
        } else {
            i
        };
        x[i as usize]
    };
    let mut d2 = vec![0.0; n];
    for _ in 0..iterations {
        for (i, d) in d2.iter_mut().enumerate() {
            let i = i as isize;
            *d = at(&x, i - 1) - 2.0 * at(&x, i) + at(&x, i + 1);
        }
        for i in 0..n {
            // ∂E/∂x_i = 2·(d2[i−1] − 2·d2[i] + d2[i+1]) (mirrored like x).
            let ii = i as isize;
            let g = 2.0 * (at(&d2, ii - 1) - 2.0 * at(&d2, ii) + at(&d2, ii + 1));
            x[i] = (x[i] - g / 32.0).clamp(bounds[i].0, bounds[i].1);
        }
        if pin_start {
            x[0] = x0[0];
        }
    }
    x
}

/// One round's smoothing: its input (DP values, tube), output and binomial passes.
#[derive(Clone, Debug, Default)]
pub struct Smoothed {
    /// The DP path's values per column, rad.
    pub x0: Vec<f64>,
    /// The tube per column, rad.
    pub bounds: Vec<(f64, f64)>,
    /// The smoothed and faired values per column, rad.
    pub x: Vec<f64>,
    /// Binomial passes.
    pub passes: usize,
}

/// Between planning rounds: set `x[i]` back to `prev.x[i]` wherever neither the DP values `x0`
/// nor the tube `bounds` differ from `prev`'s within `reach` columns of i. The binomial passes
/// move a value by at most one column per pass and the fairing's influence decays within a
/// few tens of columns, so a change farther away moves such a column only by tiny amounts
/// (≤ 5·10⁻¹² rad on the milling path with `reach` = passes + 40); keeping it bit-identical
/// lets the sample check take over its samples. The junction to the re-smoothed columns is as
/// smooth as those amounts. No-op when the column counts differ.
pub fn keep_unchanged(
    x: &mut [f64],
    x0: &[f64],
    bounds: &[(f64, f64)],
    prev: &Smoothed,
    reach: usize,
) {
    let n = x.len();
    if prev.x.len() != n || prev.x0.len() != n || x0.len() != n || bounds.len() != n {
        return;
    }
    // Prefix counts of the changed columns.
    let mut changed = vec![0usize; n + 1];
    for i in 0..n {
        let c = x0[i].to_bits() != prev.x0[i].to_bits()
            || bounds[i].0.to_bits() != prev.bounds[i].0.to_bits()
            || bounds[i].1.to_bits() != prev.bounds[i].1.to_bits();
        changed[i + 1] = changed[i] + c as usize;
    }
    for (i, xi) in x.iter_mut().enumerate() {
        let a = i.saturating_sub(reach);
        let b = (i + reach + 1).min(n);
        if changed[b] == changed[a] {
            *xi = prev.x[i];
        }
    }
}

/// A C² piecewise-quintic through knots (t_i, x_i, ẋ_i, ẍ_i).
#[derive(Clone, Debug, Default)]
pub struct QuinticHermite {
    t: Vec<f64>,
    x: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
}

impl QuinticHermite {
    /// Knots at strictly increasing `t` (duplicates are merged) with values `x`; derivatives by
    /// three-point differences, zero velocity and acceleration at both ends.
    pub fn through(t: &[f64], x: &[f64]) -> Self {
        let mut tt = Vec::with_capacity(t.len());
        let mut xx = Vec::with_capacity(t.len());
        for (&ti, &xi) in t.iter().zip(x) {
            if tt.last().is_some_and(|&tl: &f64| ti <= tl + 1e-12) {
                continue;
            }
            tt.push(ti);
            xx.push(xi);
        }
        let n = tt.len();
        let mut v = vec![0.0; n];
        let mut a = vec![0.0; n];
        for i in 1..n.saturating_sub(1) {
            let (h0, h1) = (tt[i] - tt[i - 1], tt[i + 1] - tt[i]);
            let (d0, d1) = ((xx[i] - xx[i - 1]) / h0, (xx[i + 1] - xx[i]) / h1);
            v[i] = (h1 * d0 + h0 * d1) / (h0 + h1);
            a[i] = 2.0 * (d1 - d0) / (h0 + h1);
        }
        Self { t: tt, x: xx, v, a }
    }

    /// (x, ẋ, ẍ) at time `t` (held constant outside the knots).
    pub fn eval(&self, t: f64) -> (f64, f64, f64) {
        let n = self.t.len();
        if n == 0 {
            return (0.0, 0.0, 0.0);
        }
        if n == 1 || t <= self.t[0] || t.is_nan() {
            return (self.x[0], 0.0, 0.0);
        }
        if t >= self.t[n - 1] {
            return (self.x[n - 1], 0.0, 0.0);
        }
        let k = self.t.partition_point(|&tk| tk <= t) - 1;
        let h = self.t[k + 1] - self.t[k];
        let u = (t - self.t[k]) / h;
        let (p0, p1) = (self.x[k], self.x[k + 1]);
        let (v0, v1) = (self.v[k] * h, self.v[k + 1] * h);
        let (a0, a1) = (self.a[k] * h * h, self.a[k + 1] * h * h);
        // Quintic Hermite basis on u ∈ [0, 1] and its first two derivatives.
        let (u2, u3, u4, u5) = (u * u, u * u * u, u * u * u * u, u * u * u * u * u);
        let h00 = 1.0 - 10.0 * u3 + 15.0 * u4 - 6.0 * u5;
        let h01 = 10.0 * u3 - 15.0 * u4 + 6.0 * u5;
        let h10 = u - 6.0 * u3 + 8.0 * u4 - 3.0 * u5;
        let h11 = -4.0 * u3 + 7.0 * u4 - 3.0 * u5;
        let h20 = 0.5 * (u2 - 3.0 * u3 + 3.0 * u4 - u5);
        let h21 = 0.5 * (u3 - 2.0 * u4 + u5);
        let d00 = -30.0 * u2 + 60.0 * u3 - 30.0 * u4;
        let d10 = 1.0 - 18.0 * u2 + 32.0 * u3 - 15.0 * u4;
        let d11 = -12.0 * u2 + 28.0 * u3 - 15.0 * u4;
        let d20 = 0.5 * (2.0 * u - 9.0 * u2 + 12.0 * u3 - 5.0 * u4);
        let d21 = 0.5 * (3.0 * u2 - 8.0 * u3 + 5.0 * u4);
        let s00 = -60.0 * u + 180.0 * u2 - 120.0 * u3;
        let s10 = -36.0 * u + 96.0 * u2 - 60.0 * u3;
        let s11 = -24.0 * u + 84.0 * u2 - 60.0 * u3;
        let s20 = 0.5 * (2.0 - 18.0 * u + 36.0 * u2 - 20.0 * u3);
        let s21 = 0.5 * (6.0 * u - 24.0 * u2 + 20.0 * u3);
        let x = h00 * p0 + h01 * p1 + h10 * v0 + h11 * v1 + h20 * a0 + h21 * a1;
        let xd = d00 * (p0 - p1) + d10 * v0 + d11 * v1 + d20 * a0 + d21 * a1;
        let xdd = s00 * (p0 - p1) + s10 * v0 + s11 * v1 + s20 * a0 + s21 * a1;
        (x, xd / h, xdd / (h * h))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quintic_hermite_interpolates_and_is_c2() {
        let t: Vec<f64> = (0..40)
            .map(|i| 0.05 * i as f64 + 0.001 * (i % 3) as f64)
            .collect();
        let x: Vec<f64> = t.iter().map(|&ti| (2.0 * ti).sin()).collect();
        let q = QuinticHermite::through(&t, &x);
        for (ti, xi) in t.iter().zip(&x) {
            assert!((q.eval(*ti).0 - xi).abs() < 1e-12);
        }
        assert_eq!(q.eval(t[0]), (x[0], 0.0, 0.0));
        // Continuity across every knot and derivatives by finite differences.
        let e = 1e-9;
        for &tk in &t[1..t.len() - 1] {
            let (l, r) = (q.eval(tk - e), q.eval(tk + e));
            assert!(
                (l.0 - r.0).abs() < 1e-7 && (l.1 - r.1).abs() < 1e-6 && (l.2 - r.2).abs() < 1e-3,
                "{tk}: {l:?} {r:?}"
            );
        }
        for k in 100..1800 {
            let tk = 0.001 * k as f64 + 0.0003;
            let (p, v, a) = q.eval(tk);
            let (pm, vm, _) = q.eval(tk - 1e-6);
            let (pp, vp, _) = q.eval(tk + 1e-6);
            assert!(((pp - pm) / 2e-6 - v).abs() < 1e-5, "{tk}");
            assert!(((vp - vm) / 2e-6 - a).abs() < 1e-3, "{tk}");
            assert!((p - (2.0 * tk).sin()).abs() < 0.01);
        }
    }

    #[test]
    fn unchanged_columns_keep_the_last_rounds_values() {
        let n = 100;
        let x0: Vec<f64> = vec![0.0; n];
        let b: Vec<(f64, f64)> = vec![(-1.0, 1.0); n];
        let prev = Smoothed {
            x0: x0.clone(),
            bounds: b.clone(),
            x: vec![0.5; n],
            passes: 3,
        };
        // Column 50's input changed: columns within 10 of it keep the new values.
        let mut x0n = x0.clone();
        x0n[50] = 0.1;
        let mut x = vec![0.25; n];
        keep_unchanged(&mut x, &x0n, &b, &prev, 10);
        for (i, v) in x.iter().enumerate() {
            let expect = if (40..=60).contains(&i) { 0.25 } else { 0.5 };
            assert_eq!(*v, expect, "column {i}");
        }
        // A changed tube counts too; a different column count is left alone.
        let mut bn = b.clone();
        bn[0].1 = 0.9;
        let mut x = vec![0.25; n];
        keep_unchanged(&mut x, &x0, &bn, &prev, 10);
        assert!(x[..=10].iter().all(|&v| v == 0.25) && x[11..].iter().all(|&v| v == 0.5));
        let mut x = vec![0.25; n - 1];
        keep_unchanged(&mut x, &x0[..n - 1], &b[..n - 1], &prev, 10);
        assert!(x.iter().all(|&v| v == 0.25));
    }

    #[test]
    fn smoothing_respects_the_tube_and_the_pin() {
        let x0: Vec<f64> = (0..50).map(|i| if i < 25 { 0.0 } else { 1.0 }).collect();
        let b: Vec<(f64, f64)> = (0..50)
            .map(|i| if i == 30 { (0.9, 1.0) } else { (-1.0, 2.0) })
            .collect();
        let x = smooth_in_tube(&x0, &b, 200, true);
        assert_eq!(x[0], 0.0);
        assert!(x[30] >= 0.9);
        assert!(x.windows(2).all(|w| (w[1] - w[0]).abs() < 0.2));
    }
}
