//! Closed intervals for the one redundant acceleration: every joint limit (acceleration,
//! velocity, position with braking distance) becomes an interval for the scalar nullspace
//! coordinate, and the controllers intersect them. Shared by the hexapod and the serial
//! controller. Pure, allocation-free.

use nalgebra::Vector3;

/// A closed interval for α, possibly empty (lo > hi).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Interval {
    pub(crate) lo: f64,
    pub(crate) hi: f64,
}

impl Interval {
    /// The whole real line.
    pub(crate) const ALL: Self = Self {
        lo: f64::NEG_INFINITY,
        hi: f64::INFINITY,
    };

    /// Intersect with {α : lo ≤ c + d·α ≤ hi}. Returns false if the constraint alone is
    /// infeasible (d ≈ 0 and c outside).
    pub(crate) fn constrain(&mut self, c: f64, d: f64, lo: f64, hi: f64) -> bool {
        if d.abs() < 1e-12 {
            return c >= lo && c <= hi;
        }
        let (a, b) = ((lo - c) / d, (hi - c) / d);
        let (a, b) = if d > 0.0 { (a, b) } else { (b, a) };
        self.lo = self.lo.max(a);
        self.hi = self.hi.min(b);
        true
    }

    /// Intersect with {α : |p + q·α| ≤ r} (a norm bound on a 3-vector affine in α: a ball
    /// joint's angular velocity or acceleration). Returns false if the constraint alone is
    /// infeasible; the interval is then narrowed to the α of least |p + q·α| (the least
    /// violation), or left as it was if that is outside it.
    pub(crate) fn constrain_norm(&mut self, p: &Vector3<f64>, q: &Vector3<f64>, r: f64) -> bool {
        let qq = q.norm_squared();
        let pp = p.norm_squared();
        if qq < 1e-24 {
            return pp <= r * r;
        }
        let pq = p.dot(q);
        let disc = pq * pq - qq * (pp - r * r);
        if disc < 0.0 {
            let a = -pq / qq;
            if a >= self.lo && a <= self.hi {
                self.lo = a;
                self.hi = a;
            }
            return false;
        }
        let s = disc.sqrt();
        self.lo = self.lo.max((-pq - s) / qq);
        self.hi = self.hi.min((-pq + s) / qq);
        true
    }

    /// The intersection of two intervals.
    pub(crate) fn intersect(&self, o: &Self) -> Self {
        Self {
            lo: self.lo.max(o.lo),
            hi: self.hi.min(o.hi),
        }
    }

    /// Whether no α satisfies it.
    pub(crate) fn is_empty(&self) -> bool {
        self.lo > self.hi
    }

    /// The value nearest to `v` inside (for a non-empty interval).
    pub(crate) fn clamp(&self, v: f64) -> f64 {
        v.max(self.lo).min(self.hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_norm_bound_is_the_interval_of_its_quadratic() {
        let (p, q) = (Vector3::new(0.3, -0.2, 0.1), Vector3::new(1.0, 0.5, -0.25));
        let mut iv = Interval::ALL;
        assert!(iv.constrain_norm(&p, &q, 0.5));
        // On the ends |p + qα| = r, inside below, outside above.
        for (a, want) in [(iv.lo, 0.5), (iv.hi, 0.5)] {
            assert!(((p + q * a).norm() - want).abs() < 1e-12);
        }
        assert!((p + q * (0.5 * (iv.lo + iv.hi))).norm() < 0.5);
        assert!((p + q * (iv.hi + 1e-6)).norm() > 0.5 && (p + q * (iv.lo - 1e-6)).norm() > 0.5);
        // Infeasible: r below the distance of the line from the origin; narrowed to the closest α.
        let mut iv = Interval::ALL;
        assert!(!iv.constrain_norm(&p, &q, 0.01));
        assert_eq!(iv.lo, iv.hi);
        let a = iv.lo;
        assert!((p + q * a).norm() <= (p + q * (a + 1e-4)).norm());
        assert!((p + q * a).norm() <= (p + q * (a - 1e-4)).norm());
    }
}
