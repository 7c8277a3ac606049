//! Absolute-deadline schedule of the loop: release times, missed periods, skip or catch-up.
//!
//! Pure arithmetic on nanosecond timestamps (no clock, no sleeping), so the policy is unit
//! tested with synthetic times. Period k is released at `t0 + k·T` and must finish by
//! `t0 + (k+1)·T`. A wake-up at or after the end of its own period means whole periods were
//! missed; the [`OverrunPolicy`] decides what happens to them.

use crate::config::OverrunPolicy;

/// What the loop should do for the period it just woke up for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Wake {
    /// Index of the period to execute now.
    pub cycle: u64,
    /// Its release time, ns.
    pub release_ns: u64,
    /// Its deadline (end of period), ns.
    pub deadline_ns: u64,
    /// Wake-up latency relative to the period originally slept for, ns.
    pub wakeup_latency_ns: u64,
    /// Periods skipped before this one.
    pub skipped: u64,
    /// This period runs late, back-to-back (catch-up policy).
    pub catch_up: bool,
}

/// See the module docs.
#[derive(Clone, Copy, Debug)]
pub struct Schedule {
    t0_ns: u64,
    period_ns: u64,
    next: u64,
    policy: OverrunPolicy,
}

impl Schedule {
    /// First release at `t0_ns`.
    pub fn new(t0_ns: u64, period_ns: u64, policy: OverrunPolicy) -> Self {
        Self {
            t0_ns,
            period_ns: period_ns.max(1),
            next: 0,
            policy,
        }
    }

    /// Release time of the next period to sleep for.
    #[inline]
    pub fn next_release_ns(&self) -> u64 {
        self.t0_ns + self.next * self.period_ns
    }

    /// Account for a wake-up at `now_ns` (≥ [`Self::next_release_ns`]) and advance.
    #[inline]
    pub fn on_wake(&mut self, now_ns: u64) -> Wake {
        let slept_for = self.next_release_ns();
        let latency = now_ns.saturating_sub(slept_for);
        let behind = latency / self.period_ns; // whole periods already over
        let (skipped, catch_up) = match self.policy {
            OverrunPolicy::Skip => (behind, false),
            OverrunPolicy::CatchUp { max_cycles } => {
                (behind.saturating_sub(max_cycles), behind > 0)
            }
        };
        let cycle = self.next + skipped;
        self.next = cycle + 1;
        let release_ns = self.t0_ns + cycle * self.period_ns;
        Wake {
            cycle,
            release_ns,
            deadline_ns: release_ns + self.period_ns,
            wakeup_latency_ns: latency,
            skipped,
            catch_up,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: u64 = 1_000_000;

    #[test]
    fn on_time_wake_ups_advance_by_one() {
        let mut s = Schedule::new(10 * T, T, OverrunPolicy::Skip);
        for k in 0..5 {
            let r = s.next_release_ns();
            assert_eq!(r, 10 * T + k * T);
            let w = s.on_wake(r + 30_000);
            assert_eq!((w.cycle, w.skipped, w.catch_up), (k, 0, false));
            assert_eq!(w.wakeup_latency_ns, 30_000);
            assert_eq!(w.deadline_ns, r + T);
        }
    }

    #[test]
    fn skip_jumps_to_the_newest_period() {
        let mut s = Schedule::new(0, T, OverrunPolicy::Skip);
        s.on_wake(0);
        // slept for period 1, woke 3.5 periods late: periods 1, 2, 3 are over, run 4
        let w = s.on_wake(T + 3 * T + T / 2);
        assert_eq!((w.cycle, w.skipped, w.catch_up), (4, 3, false));
        assert_eq!(w.release_ns, 4 * T);
        assert_eq!(s.next_release_ns(), 5 * T);
    }

    #[test]
    fn catch_up_runs_late_periods_up_to_the_cap() {
        let mut s = Schedule::new(0, T, OverrunPolicy::CatchUp { max_cycles: 2 });
        s.on_wake(0);
        // slept for 1, woke at 4.5 T: behind 3, cap 2 → skip 1, run 2 late
        let w = s.on_wake(4 * T + T / 2);
        assert_eq!((w.cycle, w.skipped, w.catch_up), (2, 1, true));
        // the next release (3 T) is already past: run it at once, still late
        let w = s.on_wake(4 * T + T / 2 + 1000);
        assert_eq!((w.cycle, w.skipped, w.catch_up), (3, 0, true));
        // period 4 is the current one: on time again
        let w = s.on_wake(4 * T + T / 2 + 2000);
        assert_eq!((w.cycle, w.skipped, w.catch_up), (4, 0, false));
    }
}
