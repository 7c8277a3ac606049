//! CLOCK_MONOTONIC in nanoseconds and sleeping to absolute deadlines on it, and the [`Clock`]
//! the loop is generic over.
//!
//! Thin, allocation-free wrappers over `clock_gettime` and `clock_nanosleep(TIMER_ABSTIME)`.
//! Safe to call from the loop thread. No policy lives here (what to do when late is the loop's
//! business).
//!
//! [`crate::rt_loop::run`] reads time and sleeps only through a [`Clock`]: the daemon passes
//! [`Monotonic`] (the two functions below, unchanged behaviour); a test or the fuzz passes a
//! [`SimClock`], whose time jumps to the release time at once plus a wake-up delay the
//! simulated world chooses (late and skipped periods on demand, deterministic), and whose
//! sleep is where that world runs between two periods (read the published commands, publish
//! the next setpoints).

use core::cell::Cell;

/// The loop's view of time: read it, sleep to an absolute deadline. Implementations used on
/// the loop thread must not allocate, lock or block other than in `sleep_until_ns`.
pub trait Clock {
    /// Now, ns (CLOCK_MONOTONIC for the real clock).
    fn now_ns(&mut self) -> u64;
    /// Return at or after `deadline_ns` (at once if it has passed).
    fn sleep_until_ns(&mut self, deadline_ns: u64);
}

/// The real clock: CLOCK_MONOTONIC and `clock_nanosleep(TIMER_ABSTIME)`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Monotonic;

impl Clock for Monotonic {
    #[inline]
    fn now_ns(&mut self) -> u64 {
        monotonic_ns()
    }
    #[inline]
    fn sleep_until_ns(&mut self, deadline_ns: u64) {
        sleep_until_ns(deadline_ns)
    }
}

/// What a [`SimClock`] runs while the loop sleeps.
pub trait SimWorld {
    /// The loop, at simulated time `now_ns`, sleeps until `deadline_ns`. Run the world up to
    /// the wake-up and return the wake-up time: `deadline_ns` for an on-time wake-up, later for
    /// a late one (one period or more later makes the loop skip or catch up periods). A value
    /// before `max(now_ns, deadline_ns)` is taken as that.
    fn sleep(&mut self, now_ns: u64, deadline_ns: u64) -> u64;
}

/// A simulated clock: time stands still except in `sleep_until_ns` (jumps to the wake-up time
/// the [`SimWorld`] returns) and where someone advances it ([`SimClock::time`] is shared: e.g. a
/// controller wrapper that simulates compute time). Allocation-free.
pub struct SimClock<'a, W> {
    /// Simulated now, ns.
    pub time: &'a Cell<u64>,
    /// The world run between periods.
    pub world: W,
}

impl<'a, W: SimWorld> SimClock<'a, W> {
    /// A clock reading `time`, running `world` while the loop sleeps.
    pub fn new(time: &'a Cell<u64>, world: W) -> Self {
        Self { time, world }
    }
}

impl<W: SimWorld> Clock for SimClock<'_, W> {
    #[inline]
    fn now_ns(&mut self) -> u64 {
        self.time.get()
    }
    #[inline]
    fn sleep_until_ns(&mut self, deadline_ns: u64) {
        let now = self.time.get();
        let wake = self.world.sleep(now, deadline_ns);
        self.time.set(wake.max(now).max(deadline_ns));
    }
}

/// Nanoseconds of CLOCK_MONOTONIC (same clock as the `*_ns` fields of the ABI).
#[inline]
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    (ts.tv_sec as u64)
        .wrapping_mul(1_000_000_000)
        .wrapping_add(ts.tv_nsec as u64)
}

/// Sleep until CLOCK_MONOTONIC reaches `deadline_ns` (returns at once if it already has).
/// Interrupted sleeps are resumed, so this returns only at or after the deadline.
#[inline]
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                core::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sleeps_to_an_absolute_deadline() {
        let t0 = monotonic_ns();
        sleep_until_ns(t0 + 2_000_000);
        assert!(monotonic_ns() >= t0 + 2_000_000);
        // A deadline in the past returns immediately (no assertion on how fast: shared VM).
        sleep_until_ns(t0);
    }

    #[test]
    fn the_simulated_clock_jumps_to_the_wake_up_the_world_chooses() {
        struct Late(u64);
        impl SimWorld for Late {
            fn sleep(&mut self, _now: u64, deadline: u64) -> u64 {
                deadline + self.0
            }
        }
        let t = Cell::new(100);
        let mut c = SimClock::new(&t, Late(7));
        assert_eq!(c.now_ns(), 100);
        c.sleep_until_ns(1_000);
        assert_eq!(c.now_ns(), 1_007);
        t.set(t.get() + 50); // someone simulates compute time
        c.world.0 = 0;
        c.sleep_until_ns(10); // in the past: returns at once, time never goes back
        assert_eq!(c.now_ns(), 1_057);
    }
}
