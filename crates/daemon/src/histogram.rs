//! A preallocated, lock-free latency histogram: one writer (the loop or publisher thread),
//! any number of readers (the telemetry thread).
//!
//! Log-linear buckets like HdrHistogram with 5 significant bits: values below 64 are exact,
//! larger ones fall into buckets at most 1/32 (3.2 %) wide relative to their value; the maximum
//! is kept exactly. `record` is O(1), never allocates and never locks: each bucket is an
//! `AtomicU64` written only by its single writer with relaxed load + store. Readers may see a
//! record half-applied (bucket counted, maximum not yet), which is harmless for telemetry.

use core::sync::atomic::{AtomicU64, Ordering::Relaxed};

const SUB_BITS: u32 = 5;
const HALF: u64 = 1 << SUB_BITS; // 32
const LINEAR: u64 = 2 * HALF; // values below this are exact
const BUCKETS: usize = (LINEAR + (63 - SUB_BITS as u64 - 1) * HALF + HALF) as usize;

/// Percentiles of one histogram, ns.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Percentiles {
    /// Number of values recorded.
    pub count: u64,
    /// Median (upper edge of its bucket).
    pub p50: u64,
    /// 99th percentile (upper edge of its bucket).
    pub p99: u64,
    /// Exact maximum.
    pub max: u64,
}

/// See the module docs.
pub struct AtomicHistogram {
    buckets: Box<[AtomicU64]>,
    max: AtomicU64,
}

impl Default for AtomicHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl AtomicHistogram {
    /// Allocates all buckets (≈15 KiB). Cold path.
    pub fn new() -> Self {
        Self {
            buckets: (0..BUCKETS).map(|_| AtomicU64::new(0)).collect(),
            max: AtomicU64::new(0),
        }
    }

    #[inline]
    fn index(v: u64) -> usize {
        if v < LINEAR {
            return v as usize;
        }
        let msb = 63 - v.leading_zeros() as u64;
        let shift = msb - SUB_BITS as u64;
        (LINEAR + (shift - 1) * HALF + ((v >> shift) - HALF)) as usize
    }

    /// Largest value that falls into bucket `i`.
    fn upper_edge(i: usize) -> u64 {
        let i = i as u64;
        if i < LINEAR {
            return i;
        }
        let j = i - LINEAR;
        let shift = j / HALF + 1;
        let m = j % HALF + HALF;
        ((m + 1) << shift).wrapping_sub(1)
    }

    /// Record one value. Must be called from one thread only (the owner).
    #[inline]
    pub fn record(&self, v: u64) {
        let b = &self.buckets[Self::index(v).min(BUCKETS - 1)];
        b.store(b.load(Relaxed).wrapping_add(1), Relaxed);
        if v > self.max.load(Relaxed) {
            self.max.store(v, Relaxed);
        }
    }

    /// Forget everything recorded. Only while the writer is quiescent (not recording), e.g. to
    /// drop a warm-up phase; a concurrent `record` may be lost or half-kept.
    pub fn reset(&self) {
        for b in self.buckets.iter() {
            b.store(0, Relaxed);
        }
        self.max.store(0, Relaxed);
    }

    /// p50, p99 and max of everything recorded so far. Reader side, O(buckets).
    pub fn percentiles(&self) -> Percentiles {
        let count: u64 = self.buckets.iter().map(|b| b.load(Relaxed)).sum();
        let max = self.max.load(Relaxed);
        if count == 0 {
            return Percentiles::default();
        }
        let at = |q_per_mille: u64| {
            let rank = (count * q_per_mille).div_ceil(1000).max(1);
            let mut seen = 0;
            for (i, b) in self.buckets.iter().enumerate() {
                seen += b.load(Relaxed);
                if seen >= rank {
                    return Self::upper_edge(i).min(max);
                }
            }
            max
        };
        Percentiles {
            count,
            p50: at(500),
            p99: at(990),
            max,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_are_contiguous_and_tight() {
        let mut prev_upper = None::<u64>;
        for i in 0..BUCKETS {
            let up = AtomicHistogram::upper_edge(i);
            if let Some(p) = prev_upper {
                assert!(up > p, "bucket {i}");
                // lower edge of bucket i is p + 1; its width relative to it is ≤ 1/32
                assert!((up - p - 1) * 32 <= p + 1, "bucket {i} too wide");
                assert_eq!(AtomicHistogram::index(p + 1), i);
            }
            assert_eq!(AtomicHistogram::index(up), i);
            prev_upper = Some(up);
        }
    }

    #[test]
    fn percentiles_of_a_known_distribution() {
        let h = AtomicHistogram::new();
        for v in 1..=1000u64 {
            h.record(v * 1000);
        }
        let p = h.percentiles();
        assert_eq!(p.count, 1000);
        assert_eq!(p.max, 1_000_000);
        assert!((500_000..=516_000).contains(&p.p50), "{p:?}");
        assert!((990_000..=1_000_000).contains(&p.p99), "{p:?}");
    }
}
