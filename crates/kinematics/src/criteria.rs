//! Performance criteria h: the 2-norm condition number of a Jacobian and the hyperbolic
//! joint-limit potential (zero in the central band of each joint's range) with its gradient.
//!
//! Pure functions, no allocation, no panics: a singular matrix gives h = +∞, never a NaN.

use nalgebra::Matrix6;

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
