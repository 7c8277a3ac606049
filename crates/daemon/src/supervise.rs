//! Supervision of the daemon's threads and the panic policy of the service (issue 25 item 6).
//!
//! **Heartbeats.** Each thread the daemon needs advances its own counter while it works: the
//! loop its `heartbeat` (every period), the publisher `publisher_beat` (every pass, at least
//! every 20 ms), the telemetry thread `telemetry_beat` (every 10 ms) and the job thread
//! `job_beat` (every 1 ms while idle). [`Heartbeats::check`] runs on the supervisor (the
//! `run` thread) once per supervision interval and names every thread whose counter did not
//! move since the previous check; [`crate::run`] sends `WATCHDOG=1` only when it names none.
//! The job thread is allowed to block while it answers one request (planning, waiting for the
//! loop) for up to [`JOB_REQUEST_LIMIT`] from `job_busy_since_ns`: planning is bounded by
//! [`motiongen_ipc::MAX_JOB_PLANNING_MS`] (checked inside the planner), the loop hand-offs by
//! their answer timeouts. A thread that has *ended* is found by its `JoinHandle`
//! ([`crate::Daemon::ended_thread`]): the daemon then stops in a controlled way and exits
//! non-zero naming it ([`crate::StartError::ThreadEnded`]).
//!
//! **Panics.** [`install_panic_hook`] (installed by `motiongen run` only, never by the library
//! or a test harness) makes any panic on any thread end the process at once: one line on
//! stderr naming the thread, the message, the location and the CLOCK_MONOTONIC time, then
//! `abort()` (SIGABRT: systemd restarts the unit, the drive side quick-stops on the missing
//! commands). Unwinding is not an option for a service whose threads share state: a panic on
//! the loop thread used to unwind, the supervisor exited 2 with no controlled stop and no record
//! of why. `panic = "abort"` in the release profile would do the same for the binary but not
//! for the test harness (cargo ignores it there), and it would build every dependency twice for
//! `cargo test` (unwind for the harness, abort for the binary the e2e tests spawn). With the
//! hook, in-process tests and `#[should_panic]` keep unwinding as before.
//!
//! Cold code: the supervisor and the hook never run on the loop thread's steady state (the hook
//! runs on whichever thread panicked; on the loop that thread is then lost anyway).

use crate::counters::Counters;
use core::sync::atomic::Ordering::Relaxed;
use std::time::Duration;

/// A thread the daemon needs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ThreadKind {
    /// The real-time loop (`mg-loop`).
    Loop,
    /// The command publisher (`mg-publisher`).
    Publisher,
    /// Log events and the status record (`mg-telemetry`).
    Telemetry,
    /// Path-job requests and planning (`mg-jobs`).
    Jobs,
}

impl ThreadKind {
    /// Every kind, in supervision order.
    pub const ALL: [Self; 4] = [Self::Loop, Self::Publisher, Self::Telemetry, Self::Jobs];

    /// Short name, as in log fields (`thread = "publisher"`).
    pub const fn name(self) -> &'static str {
        match self {
            Self::Loop => "loop",
            Self::Publisher => "publisher",
            Self::Telemetry => "telemetry",
            Self::Jobs => "jobs",
        }
    }

    /// The OS thread name (`/proc/<pid>/task/*/comm`, panic lines).
    pub const fn thread_name(self) -> &'static str {
        match self {
            Self::Loop => "mg-loop",
            Self::Publisher => "mg-publisher",
            Self::Telemetry => "mg-telemetry",
            Self::Jobs => "mg-jobs",
        }
    }

    fn beat(self, c: &Counters) -> u64 {
        match self {
            Self::Loop => c.heartbeat.load(Relaxed),
            Self::Publisher => c.publisher_beat.load(Relaxed),
            Self::Telemetry => c.telemetry_beat.load(Relaxed),
            Self::Jobs => c.job_beat.load(Relaxed),
        }
    }
}

/// Longest time the job thread may spend on one request before it counts as stalled: the
/// planning bound, the loop hand-offs' answer timeouts (a submit waits for the loop's first
/// command and for the load; the reply for its status record) and a margin.
pub const JOB_REQUEST_LIMIT: Duration =
    Duration::from_millis(motiongen_ipc::MAX_JOB_PLANNING_MS as u64 + 8_000);

/// Supervision interval without a systemd watchdog.
pub const DEFAULT_INTERVAL: Duration = Duration::from_millis(500);

/// The heartbeats seen at the previous check, and which threads were reported stalled.
#[derive(Clone, Copy, Debug)]
pub struct Heartbeats {
    last: [u64; 4],
    reported: [bool; 4],
}

/// What one check found: per thread (in [`ThreadKind::ALL`] order) whether it is stalled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Health {
    /// Stalled threads.
    pub stalled: [bool; 4],
}

impl Health {
    /// Every thread advanced: the watchdog may be fed.
    pub fn all_alive(&self) -> bool {
        !self.stalled.iter().any(|s| *s)
    }

    /// The stalled threads.
    pub fn stalled_threads(&self) -> impl Iterator<Item = ThreadKind> + '_ {
        ThreadKind::ALL
            .into_iter()
            .zip(self.stalled)
            .filter_map(|(k, s)| s.then_some(k))
    }
}

impl Heartbeats {
    /// The counters' current values as the first reference.
    pub fn new(c: &Counters) -> Self {
        Self {
            last: ThreadKind::ALL.map(|k| k.beat(c)),
            reported: [false; 4],
        }
    }

    /// Compare every heartbeat with the previous check at `now_ns` (CLOCK_MONOTONIC): a thread
    /// whose counter did not move is stalled, except the job thread while it answers one
    /// request for less than [`JOB_REQUEST_LIMIT`]. Stall episodes that start or end are
    /// passed to `report(thread, stalled)` once each (for the log).
    pub fn check(
        &mut self,
        c: &Counters,
        now_ns: u64,
        mut report: impl FnMut(ThreadKind, bool),
    ) -> Health {
        let mut stalled = [false; 4];
        for (i, k) in ThreadKind::ALL.into_iter().enumerate() {
            let beat = k.beat(c);
            let moved = beat != self.last[i];
            self.last[i] = beat;
            let busy_since = c.job_busy_since_ns.load(Relaxed);
            let excused = k == ThreadKind::Jobs
                && busy_since != 0
                && now_ns.saturating_sub(busy_since) < JOB_REQUEST_LIMIT.as_nanos() as u64;
            stalled[i] = !moved && !excused;
            if stalled[i] != self.reported[i] && (stalled[i] || moved) {
                self.reported[i] = stalled[i];
                report(k, stalled[i]);
            }
        }
        Health { stalled }
    }
}

/// A fixed buffer for the panic line: formatting never allocates or fails; what does not fit
/// is cut, control characters (a message's newlines) become spaces, so the line stays one.
struct LineBuf {
    buf: [u8; 1024],
    len: usize,
}

impl core::fmt::Write for LineBuf {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        for ch in s.chars() {
            let ch = if ch.is_control() { ' ' } else { ch };
            let mut tmp = [0u8; 4];
            let b = ch.encode_utf8(&mut tmp).as_bytes();
            // Keep room for the newline.
            if self.len + b.len() >= self.buf.len() {
                return Ok(());
            }
            self.buf[self.len..self.len + b.len()].copy_from_slice(b);
            self.len += b.len();
        }
        Ok(())
    }
}

/// The text of a panic payload (`&str` or `String`; anything else: a placeholder).
fn payload_text(p: &(dyn core::any::Any + Send)) -> &str {
    p.downcast_ref::<&str>()
        .copied()
        .or_else(|| p.downcast_ref::<String>().map(String::as_str))
        .unwrap_or("(non-string panic payload)")
}

/// The one line a panic writes, e.g. `motiongen: panic on thread 'mg-loop' at
/// crates/daemon/src/fault.rs:60:17: injected fault: panic on the loop thread (t_ns=…);
/// aborting`. `prefix` is the journal's priority prefix (`<2>` = critical) or empty.
pub fn panic_line(prefix: &str, thread: &str, location: &str, message: &str, t_ns: u64) -> String {
    let mut b = LineBuf {
        buf: [0; 1024],
        len: 0,
    };
    write_panic_line(&mut b, prefix, thread, location, message, t_ns);
    String::from_utf8_lossy(&b.buf[..b.len]).into_owned()
}

fn write_panic_line(
    b: &mut LineBuf,
    prefix: &str,
    thread: &str,
    location: &str,
    message: &str,
    t_ns: u64,
) {
    use core::fmt::Write;
    let _ = write!(
        b,
        "{prefix}motiongen: panic on thread '{thread}' at {location}: {message} (t_ns={t_ns}); aborting"
    );
    b.buf[b.len] = b'\n';
    b.len += 1;
}

/// Install the service's panic hook (module docs): one line on stderr (fd 2, written
/// directly: no lock, no allocation for the line), then `abort()`. Under systemd
/// (`$JOURNAL_STREAM` set) the line carries the priority prefix `<2>` (critical), which
/// journald strips. For `motiongen run` only.
pub fn install_panic_hook() {
    let prefix: &'static str = if std::env::var_os("JOURNAL_STREAM").is_some() {
        "<2>"
    } else {
        ""
    };
    std::panic::set_hook(Box::new(move |info| {
        let t_ns = crate::clock::monotonic_ns();
        let current = std::thread::current();
        let thread = current.name().unwrap_or("unnamed");
        let mut loc = LineBuf {
            buf: [0; 1024],
            len: 0,
        };
        if let Some(l) = info.location() {
            use core::fmt::Write;
            let _ = write!(loc, "{}:{}:{}", l.file(), l.line(), l.column());
        }
        let location = core::str::from_utf8(&loc.buf[..loc.len]).unwrap_or("?");
        let mut b = LineBuf {
            buf: [0; 1024],
            len: 0,
        };
        write_panic_line(
            &mut b,
            prefix,
            thread,
            location,
            payload_text(info.payload()),
            t_ns,
        );
        // SAFETY: write(2) of an initialised buffer of `b.len` bytes to fd 2.
        unsafe {
            libc::write(2, b.buf.as_ptr().cast(), b.len);
        }
        std::process::abort();
    }));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_thread_whose_beat_does_not_move_is_stalled_and_reported_once_per_episode() {
        let c = Counters::default();
        let mut hb = Heartbeats::new(&c);
        let mut log = Vec::new();
        let mut step = |c: &Counters, t: u64, log: &mut Vec<(ThreadKind, bool)>| {
            hb.check(c, t, |k, s| log.push((k, s)))
        };
        let beat_all = |c: &Counters, skip: Option<ThreadKind>| {
            for k in ThreadKind::ALL {
                if Some(k) != skip {
                    let a = match k {
                        ThreadKind::Loop => &c.heartbeat,
                        ThreadKind::Publisher => &c.publisher_beat,
                        ThreadKind::Telemetry => &c.telemetry_beat,
                        ThreadKind::Jobs => &c.job_beat,
                    };
                    a.fetch_add(1, Relaxed);
                }
            }
        };
        beat_all(&c, None);
        assert!(step(&c, 1, &mut log).all_alive());
        for t in 2..5 {
            beat_all(&c, Some(ThreadKind::Publisher));
            let h = step(&c, t, &mut log);
            assert_eq!(
                h.stalled_threads().collect::<Vec<_>>(),
                [ThreadKind::Publisher]
            );
        }
        beat_all(&c, None);
        assert!(step(&c, 5, &mut log).all_alive());
        assert_eq!(
            log,
            [
                (ThreadKind::Publisher, true),
                (ThreadKind::Publisher, false)
            ]
        );
    }

    #[test]
    fn the_job_thread_may_block_on_one_request_up_to_the_limit() {
        let c = Counters::default();
        let mut hb = Heartbeats::new(&c);
        let t0 = 1_000_000_000u64;
        c.job_busy_since_ns.store(t0, Relaxed);
        let limit = JOB_REQUEST_LIMIT.as_nanos() as u64;
        let jobs_stalled = |h: Health| h.stalled[3];
        c.heartbeat.fetch_add(1, Relaxed);
        assert!(!jobs_stalled(hb.check(&c, t0 + limit - 1, |_, _| {})));
        assert!(jobs_stalled(hb.check(&c, t0 + limit, |_, _| {})));
        c.job_busy_since_ns.store(0, Relaxed);
        assert!(jobs_stalled(hb.check(&c, t0 + limit + 1, |_, _| {})));
    }

    #[test]
    fn the_panic_line_is_one_line_and_names_thread_location_and_message() {
        let l = panic_line(
            "",
            "mg-loop",
            "crates/daemon/src/fault.rs:1:2",
            "two\nlines",
            42,
        );
        assert_eq!(
            l,
            "motiongen: panic on thread 'mg-loop' at crates/daemon/src/fault.rs:1:2: two lines (t_ns=42); aborting\n"
        );
        let long = "x".repeat(5000);
        let l = panic_line("<2>", "mg-jobs", "a.rs:1:1", &long, 1);
        assert!(l.len() <= 1024 && l.ends_with('\n') && l.starts_with("<2>motiongen: panic"));
        assert_eq!(l.matches('\n').count(), 1);
    }
}
