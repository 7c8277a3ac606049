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
    let (i1, i6) = (s.imax(), s.imin());
    let (s1, s6) = (s[i1], s[i6]);
    if s6 <= 0.0 || !s6.is_finite() {
        return (f64::INFINITY, None);
    }
    let h = s1 / s6;
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return (h, None);
    };
    // Second largest and second smallest singular values (the SVD may return them unordered).
    let (mut s2, mut s5) = (f64::NEG_INFINITY, f64::INFINITY);
    for k in 0..6 {
        if k != i1 {
            s2 = s2.max(s[k]);
        }
        if k != i6 {
            s5 = s5.min(s[k]);
        }
    }
    if s1 - s2 < SINGULAR_GAP_MIN * s1 || s5 - s6 < SINGULAR_GAP_MIN * s1 {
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

    #[test]
    fn cond_derivative_matches_central_differences() {
        // Random well-conditioned matrices and directions (seeded LCG).
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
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
