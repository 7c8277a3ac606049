//! CLOCK_MONOTONIC in nanoseconds and sleeping to absolute deadlines on it.
//!
//! Thin, allocation-free wrappers over `clock_gettime` and `clock_nanosleep(TIMER_ABSTIME)`.
//! Safe to call from the loop thread. No policy lives here (what to do when late is the loop's
//! business).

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
}
