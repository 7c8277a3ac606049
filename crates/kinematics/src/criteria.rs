//! Performance criteria h: the 2-norm condition number of a Jacobian and the hyperbolic
//! joint-limit potential (zero in the central band of each joint's range) with its gradient.
//!
//! Pure functions, no allocation, no panics: a singular matrix gives h = +∞, never a NaN.

use nalgebra::{Matrix6, Vector6};

/// Condition number σ_max/σ_min of a 6 × 6 matrix (bounded SVD). +∞ if singular or if the SVD
/// does not converge within its iteration cap.
pub fn cond6(m: &Matrix6<f64>) -> f64 {
    if !m.iter().all(|v| v.is_finite()) {
        return f64::INFINITY;
    }
    match m.try_svd(false, false, f64::EPSILON, 200) {
        Some(svd) => {
            let s = svd.singular_values;
            let smax = s.max();
            let smin = s.min();
            if smin <= 0.0 || !smin.is_finite() {
                f64::INFINITY
            } else {
                smax / smin
            }
        }
        None => f64::INFINITY,
    }
}

/// Relative gap (σ₁ − σ₂)/σ₁ or (σ₅ − σ₆)/σ₁ below which [`cond6_with_derivative`] calls the
/// extreme singular value repeated: its derivative is not defined there (σ_max and σ_min are
/// only Lipschitz where two singular values cross), and the singular vectors of a near-repeated
/// pair carry errors of about ε/gap.
pub const SINGULAR_GAP_MIN: f64 = 1e-9;

/// Indices of σ_max and σ_min in `s` (the first of equal values) and whether both stand apart
/// from the other four by at least [`SINGULAR_GAP_MIN`]·σ_max (where ∂h/∂s exists): the rule of
/// [`cond6_with_derivative`] and [`WarmCond::cond_with_derivative`].
fn extreme_singular_values(s: &[f64; 6]) -> (usize, usize, bool) {
    let (mut i1, mut i6) = (0, 0);
    for k in 1..6 {
        if s[k] > s[i1] {
            i1 = k;
        }
        if s[k] < s[i6] {
            i6 = k;
        }
    }
    // Second largest and second smallest (the values may come unordered).
    let (mut s2, mut s5) = (f64::NEG_INFINITY, f64::INFINITY);
    for (k, &sk) in s.iter().enumerate() {
        if k != i1 {
            s2 = s2.max(sk);
        }
        if k != i6 {
            s5 = s5.min(sk);
        }
    }
    let (s1, s6) = (s[i1], s[i6]);
    let repeated = s1 - s2 < SINGULAR_GAP_MIN * s1 || s5 - s6 < SINGULAR_GAP_MIN * s1;
    (i1, i6, !repeated)
}

/// h = cond(M) and its derivative along a direction from one SVD (U and V): for M(s) with
/// ∂M/∂s = `dm`, ∂σᵢ/∂s = uᵢᵀ·dm·vᵢ and ∂h/∂s = (∂σ₁·σ₆ − σ₁·∂σ₆)/σ₆².
///
/// Returns (h, Some(∂h/∂s)) where the derivative exists; (h, None) where it does not: M singular
/// or not finite (h = +∞), the SVD did not converge within its cap (h = +∞), `dm` not finite, or
/// σ₁ or σ₆ repeated within [`SINGULAR_GAP_MIN`]. h equals [`cond6`] to rounding (the same
/// bounded SVD, which rounds differently in the last bits when it also accumulates U and V).
pub fn cond6_with_derivative(m: &Matrix6<f64>, dm: &Matrix6<f64>) -> (f64, Option<f64>) {
    if !m.iter().all(|v| v.is_finite()) {
        return (f64::INFINITY, None);
    }
    let Some(svd) = m.try_svd(true, true, f64::EPSILON, 200) else {
        return (f64::INFINITY, None);
    };
    let s = svd.singular_values;
    let (i1, i6, separated) = extreme_singular_values(&s.into());
    let (s1, s6) = (s[i1], s[i6]);
    if s6 <= 0.0 || !s6.is_finite() {
        return (f64::INFINITY, None);
    }
    let h = s1 / s6;
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return (h, None);
    };
    if !separated {
        return (h, None);
    }
    let dsigma = |i: usize| {
        let v: Vector6<f64> = v_t.row(i).transpose();
        u.column(i).dot(&(dm * v))
    };
    let (d1, d6) = (dsigma(i1), dsigma(i6));
    let dh = (d1 - h * d6) / s6;
    (h, dh.is_finite().then_some(dh))
}

/// 2-norm condition number σ_max/σ_min of a 6 × 6 matrix by one-sided (Hestenes) Jacobi
/// (see [`WarmCond`]), cold-started.
pub fn cond6_jacobi(m: &Matrix6<f64>) -> f64 {
    WarmCond::new().cond(m)
}

/// One-sided (Hestenes) Jacobi for the 2-norm condition number of 6 × 6 matrices, warm-started
/// from the right singular vectors V of the previous call: J·V_prev has nearly orthogonal
/// columns when J is close to the previous matrix (neighbouring map cells, consecutive 1 ms
/// samples), so one or two sweeps suffice. The columns of J·V are rotated pairwise until
/// mutually orthogonal (V accumulates the rotations); the singular values are their norms.
/// Squared column norms are updated with each rotation (α' = α − tγ, β' = β + tγ) and
/// recomputed at each sweep; the iteration ends after a sweep in which every pair was
/// orthogonal to 1e-10 relative (the singular values are then accurate to rounding: the error
/// is quadratic in it). Any orthogonal V gives the same singular values, so the warm start
/// changes the cost, not the result. At most [`JACOBI_MAX_SWEEPS`] sweeps; +∞ for a singular,
/// non-finite or non-converged matrix (V is then reset to I).
///
/// Used by the planner's map and sample checks and by the controllers' analytic gradient
/// ([`WarmCond::cond_with_derivative`]: U·Σ = J·V is what the sweeps leave, so the singular
/// vectors come for free). No allocation; 288 bytes of state, `Copy`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WarmCond {
    v: [[f64; 6]; 6], // v[col][row]
}

/// Sweep cap of [`WarmCond`] (a cold start on a 6 × 6 matrix takes 6–10).
pub const JACOBI_MAX_SWEEPS: usize = 30;

impl Default for WarmCond {
    fn default() -> Self {
        Self::new()
    }
}

#[inline(always)]
fn dot6(x: &[f64; 6], y: &[f64; 6]) -> f64 {
    x[0] * y[0] + x[1] * y[1] + x[2] * y[2] + x[3] * y[3] + x[4] * y[4] + x[5] * y[5]
}

impl WarmCond {
    /// Start from V = I.
    pub fn new() -> Self {
        let mut v = [[0.0; 6]; 6];
        for (i, c) in v.iter_mut().enumerate() {
            c[i] = 1.0;
        }
        Self { v }
    }

    /// σ_max/σ_min of `m`.
    pub fn cond(&mut self, m: &Matrix6<f64>) -> f64 {
        let r = match self.sweeps(m) {
            Some(a) => {
                let (mut smax, mut smin) = (0.0f64, f64::INFINITY);
                for col in &a {
                    let n = dot6(col, col);
                    smax = smax.max(n);
                    smin = smin.min(n);
                }
                if smin > 0.0 && smax.is_finite() {
                    (smax / smin).sqrt()
                } else {
                    f64::INFINITY
                }
            }
            None => f64::INFINITY,
        };
        if !r.is_finite() {
            *self = Self::new();
        }
        r
    }

    /// h = cond(M) and ∂h/∂s for ∂M/∂s = `dm`, as [`cond6_with_derivative`] (the same rules
    /// for where the derivative does not exist: (h, None) for a singular, non-finite or
    /// non-converged M, a non-finite `dm`, or σ₁ or σ₆ repeated within [`SINGULAR_GAP_MIN`]),
    /// from the Jacobi sweeps: uᵢ = (J·V)ᵢ/σᵢ, so ∂σᵢ = (J·V)ᵢᵀ·dm·vᵢ/σᵢ.
    pub fn cond_with_derivative(
        &mut self,
        m: &Matrix6<f64>,
        dm: &Matrix6<f64>,
    ) -> (f64, Option<f64>) {
        let Some(a) = self.sweeps(m) else {
            *self = Self::new();
            return (f64::INFINITY, None);
        };
        // σᵢ = |(J·V)ᵢ|.
        let mut sv = [0.0f64; 6];
        for (sk, col) in sv.iter_mut().zip(&a) {
            *sk = dot6(col, col).sqrt();
        }
        let (i1, i6, separated) = extreme_singular_values(&sv);
        let (s1, s6) = (sv[i1], sv[i6]);
        if !(s6 > 0.0 && s1.is_finite()) {
            *self = Self::new();
            return (f64::INFINITY, None);
        }
        let h = s1 / s6;
        if !separated {
            return (h, None);
        }
        // ∂σᵢ·σᵢ = (J·V)ᵢᵀ·dm·vᵢ.
        let dsigma_sigma = |i: usize| {
            let v = &self.v[i];
            let mut s = 0.0;
            for r in 0..6 {
                let mut dv = 0.0;
                for (k, vk) in v.iter().enumerate() {
                    dv += dm[(r, k)] * vk;
                }
                s += a[i][r] * dv;
            }
            s
        };
        let (d1, d6) = (dsigma_sigma(i1) / s1, dsigma_sigma(i6) / s6);
        let dh = (d1 - h * d6) / s6;
        (h, dh.is_finite().then_some(dh))
    }

    /// The converged J·V (columns σᵢuᵢ), V updated; None for a non-finite matrix or no
    /// convergence within [`JACOBI_MAX_SWEEPS`].
    fn sweeps(&mut self, m: &Matrix6<f64>) -> Option<[[f64; 6]; 6]> {
        if !m.iter().all(|v| v.is_finite()) {
            return None;
        }
        // a = J·V, column-major.
        let mut a = [[0.0f64; 6]; 6];
        for (c, col) in a.iter_mut().enumerate() {
            let vc = &self.v[c];
            for (r, x) in col.iter_mut().enumerate() {
                let mut s = 0.0;
                for (k, vk) in vc.iter().enumerate() {
                    s += m[(r, k)] * vk;
                }
                *x = s;
            }
        }
        let v = &mut self.v;
        let mut nrm = [0.0f64; 6];
        for _ in 0..JACOBI_MAX_SWEEPS {
            for (n, col) in nrm.iter_mut().zip(&a) {
                *n = dot6(col, col);
            }
            let mut rotated = false;
            for p in 0..5 {
                for q in p + 1..6 {
                    let gamma = dot6(&a[p], &a[q]);
                    let (alpha, beta) = (nrm[p], nrm[q]);
                    if gamma.abs() <= 1e-10 * (alpha * beta).sqrt() {
                        continue;
                    }
                    rotated = true;
                    // t = tan of the rotation angle, the smaller root of t² + 2ζt − 1 = 0 with
                    // ζ = (β − α)/(2γ), written as 2γ·sgn(d)/(|d| + √(d² + 4γ²)), d = β − α:
                    // one division fewer than through ζ (γ ≠ 0 here).
                    let d = beta - alpha;
                    let t = if d == 0.0 {
                        1.0
                    } else {
                        let num = if d > 0.0 { 2.0 * gamma } else { -2.0 * gamma };
                        num / (d.abs() + (d * d + 4.0 * gamma * gamma).sqrt())
                    };
                    let c = 1.0 / (1.0 + t * t).sqrt();
                    let s = c * t;
                    let (ap, aq) = (a[p], a[q]);
                    let (vp, vq) = (v[p], v[q]);
                    for r in 0..6 {
                        a[p][r] = c * ap[r] - s * aq[r];
                        a[q][r] = s * ap[r] + c * aq[r];
                        v[p][r] = c * vp[r] - s * vq[r];
                        v[q][r] = s * vp[r] + c * vq[r];
                    }
                    nrm[p] = alpha - t * gamma;
                    nrm[q] = beta + t * gamma;
                }
            }
            if !rotated {
                return Some(a);
            }
        }
        None
    }
}

/// Fraction of each joint's range in which the limit potential is zero (the central 90 %).
pub const LIMIT_FREE_BAND: f64 = 0.9;

/// Hyperbolic joint-limit potential of one joint with range [lo, hi]: zero in the central
/// [`LIMIT_FREE_BAND`] of the range; above the upper threshold t = c + ½·band·(hi − lo) it is
/// (q − t)² / ((hi − q)·(hi − t)) — C¹ at t and +∞ at the limit (mirrored at the lower one).
/// Returns (h, ∂h/∂q). Joints without finite limits contribute 0. Outside the range: (+∞, 0).
pub fn limit_potential(q: f64, lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return (0.0, 0.0);
    }
    let c = 0.5 * (lo + hi);
    let half = 0.5 * LIMIT_FREE_BAND * (hi - lo);
    let (t_hi, t_lo) = (c + half, c - half);
    if q >= hi || q <= lo {
        return (f64::INFINITY, 0.0);
    }
    if q > t_hi {
        let w = hi - t_hi;
        let e = q - t_hi;
        let d = hi - q;
        let h = e * e / (d * w);
        let g = (2.0 * e * d + e * e) / (d * d * w);
        (h, g)
    } else if q < t_lo {
        let w = t_lo - lo;
        let e = t_lo - q;
        let d = q - lo;
        let h = e * e / (d * w);
        let g = -(2.0 * e * d + e * e) / (d * d * w);
        (h, g)
    } else {
        (0.0, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cond_of_diagonal_is_ratio() {
        let m = Matrix6::from_diagonal(&nalgebra::Vector6::new(1.0, 2.0, 3.0, 4.0, 5.0, 10.0));
        assert!((cond6(&m) - 10.0).abs() < 1e-12);
        assert_eq!(cond6(&Matrix6::zeros()), f64::INFINITY);
    }

    /// Seeded LCG in [−1, 1).
    fn lcg(mut seed: u64) -> impl FnMut() -> f64 {
        move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        }
    }

    #[test]
    fn cond_derivative_matches_central_differences() {
        // Random well-conditioned matrices and directions (seeded LCG).
        let mut rnd = lcg(7);
        let mut n = 0;
        while n < 200 {
            let m = Matrix6::from_fn(|_, _| rnd()) + Matrix6::identity() * 0.5;
            let dm = Matrix6::from_fn(|_, _| rnd());
            let (h, d) = cond6_with_derivative(&m, &dm);
            // Away from singularities: the central difference's own error grows like
            // (δ·h)² there.
            if h > 1e3 {
                continue;
            }
            n += 1;
            assert!((h - cond6(&m)).abs() <= 1e-13 * h);
            let d = d.unwrap();
            let e = 1e-6;
            let fd = (cond6(&(m + dm * e)) - cond6(&(m - dm * e))) / (2.0 * e);
            assert!(
                (d - fd).abs() <= 1e-6 * d.abs().max(h),
                "h {h} d {d} fd {fd}"
            );
        }
    }

    #[test]
    fn cond_derivative_is_undefined_at_repeated_or_zero_singular_values() {
        let d = Matrix6::from_fn(|i, j| ((i * 7 + j * 3) % 5) as f64 - 2.0);
        let diag = |v: [f64; 6]| Matrix6::from_diagonal(&nalgebra::Vector6::from_row_slice(&v));
        // Repeated σ_max, repeated σ_min, singular, not finite.
        assert_eq!(
            cond6_with_derivative(&diag([5.0, 5.0, 3.0, 2.0, 1.5, 1.0]), &d),
            (5.0, None)
        );
        assert_eq!(
            cond6_with_derivative(&diag([5.0, 4.0, 3.0, 2.0, 1.0, 1.0]), &d),
            (5.0, None)
        );
        assert_eq!(
            cond6_with_derivative(&diag([5.0, 4.0, 3.0, 2.0, 1.0, 0.0]), &d),
            (f64::INFINITY, None)
        );
        let mut nan = diag([5.0, 4.0, 3.0, 2.0, 1.0, 0.5]);
        nan[(0, 1)] = f64::NAN;
        assert_eq!(cond6_with_derivative(&nan, &d), (f64::INFINITY, None));
        // Distinct values: d/ds of σ₁/σ₆ for diag + s·D is (D₁₁σ₆ − σ₁D₆₆)/σ₆².
        let m = diag([5.0, 4.0, 3.0, 2.0, 1.5, 0.5]);
        let (h, g) = cond6_with_derivative(&m, &d);
        assert!((h - 10.0).abs() < 1e-12);
        let exact = (d[(0, 0)] * 0.5 - 5.0 * d[(5, 5)]) / 0.25;
        assert!((g.unwrap() - exact).abs() < 1e-12, "{g:?} {exact}");
    }

    #[test]
    fn jacobi_derivative_matches_the_svd_and_central_differences_cold_and_warm() {
        // The same matrices as above, each taken cold and after a warm start from a nearby
        // matrix (what consecutive samples do): h and ∂h equal cond6_with_derivative's.
        let mut rnd = lcg(11);
        let mut n = 0;
        while n < 200 {
            let m = Matrix6::from_fn(|_, _| rnd()) + Matrix6::identity() * 0.5;
            let dm = Matrix6::from_fn(|_, _| rnd());
            let (h, d) = cond6_with_derivative(&m, &dm);
            if h > 1e3 {
                continue;
            }
            n += 1;
            let d = d.unwrap();
            let mut warm = WarmCond::new();
            let _ = warm.cond(&(m + dm * 1e-3));
            for wc in [&mut WarmCond::new(), &mut warm] {
                let (hj, dj) = wc.cond_with_derivative(&m, &dm);
                assert!((hj - h).abs() <= 1e-12 * h, "{hj} vs {h}");
                let dj = dj.unwrap();
                assert!((dj - d).abs() <= 1e-8 * d.abs().max(h), "{dj} vs {d}");
                let e = 1e-6;
                let fd = (cond6(&(m + dm * e)) - cond6(&(m - dm * e))) / (2.0 * e);
                assert!((dj - fd).abs() <= 1e-6 * dj.abs().max(h), "{dj} fd {fd}");
            }
        }
        // Where the derivative does not exist: the same answers as the SVD's.
        let d = Matrix6::from_fn(|i, j| ((i * 7 + j * 3) % 5) as f64 - 2.0);
        let diag = |v: [f64; 6]| Matrix6::from_diagonal(&nalgebra::Vector6::from_row_slice(&v));
        for m in [
            diag([5.0, 5.0, 3.0, 2.0, 1.5, 1.0]),
            diag([5.0, 4.0, 3.0, 2.0, 1.0, 1.0]),
            diag([5.0, 4.0, 3.0, 2.0, 1.0, 0.0]),
        ] {
            assert_eq!(
                WarmCond::new().cond_with_derivative(&m, &d),
                cond6_with_derivative(&m, &d)
            );
        }
        let mut nan = diag([5.0, 4.0, 3.0, 2.0, 1.0, 0.5]);
        nan[(0, 1)] = f64::NAN;
        let mut wc = WarmCond::new();
        let _ = wc.cond(&(diag([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]) + d * 0.1));
        assert_eq!(wc.cond_with_derivative(&nan, &d), (f64::INFINITY, None));
        assert_eq!(wc, WarmCond::new(), "a failed call resets V");
        let m = diag([5.0, 4.0, 3.0, 2.0, 1.5, 0.5]);
        let (h, g) = WarmCond::new().cond_with_derivative(&m, &d);
        assert!((h - 10.0).abs() < 1e-12);
        let exact = (d[(0, 0)] * 0.5 - 5.0 * d[(5, 5)]) / 0.25;
        assert!((g.unwrap() - exact).abs() < 1e-12, "{g:?} {exact}");
    }

    #[test]
    fn limit_potential_gradient_matches_finite_differences() {
        let (lo, hi) = (0.6, 1.2);
        assert_eq!(limit_potential(0.9, lo, hi), (0.0, 0.0));
        for &q in &[0.601, 0.61, 0.62, 0.629, 1.171, 1.18, 1.19, 1.199] {
            let h = 1e-7;
            let fd =
                (limit_potential(q + h, lo, hi).0 - limit_potential(q - h, lo, hi).0) / (2.0 * h);
            let (_, g) = limit_potential(q, lo, hi);
            assert!(
                (g - fd).abs() <= 1e-5 * g.abs().max(1.0),
                "q={q} g={g} fd={fd}"
            );
        }
        // Continuous and zero at the thresholds, infinite at the limit.
        assert!(limit_potential(1.17 + 1e-12, lo, hi).0 < 1e-20);
        assert_eq!(limit_potential(1.2, lo, hi).0, f64::INFINITY);
        assert_eq!(
            limit_potential(0.3, f64::NEG_INFINITY, f64::INFINITY),
            (0.0, 0.0)
        );
    }
}
