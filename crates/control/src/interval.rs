//! Closed intervals for the one redundant acceleration: every joint limit (acceleration,
//! velocity, position with braking distance) becomes an interval for the scalar nullspace
//! coordinate, and the controllers intersect them. Shared by the hexapod and the serial
//! controller. Pure, allocation-free.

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
