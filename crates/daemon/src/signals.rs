//! SIGTERM/SIGINT as synchronous events for the supervisor.
//!
//! [`TerminationSignals::block`] blocks both signals in the calling thread, so every thread it
//! spawns later (the loop in particular) inherits the mask and is never interrupted, and the
//! supervisor collects them with `sigtimedwait`. Threads that existed before (a test harness, a
//! logging thread of the host program) may still receive them; for those a minimal
//! async-signal-safe handler only records the signal number, which [`TerminationSignals::wait`]
//! also reports. Either way the default action (terminate at once) never happens, so the
//! controlled stop always runs. Cold path only.

use core::sync::atomic::{AtomicI32, Ordering::Relaxed};
use std::time::Duration;

static PENDING: AtomicI32 = AtomicI32::new(0);

extern "C" fn record(sig: libc::c_int) {
    PENDING.store(sig, Relaxed);
}

/// The blocked set {SIGTERM, SIGINT}.
pub struct TerminationSignals {
    set: libc::sigset_t,
}

impl TerminationSignals {
    /// Install the recording handler and block SIGTERM and SIGINT in the calling thread (and
    /// every thread it spawns later).
    pub fn block() -> std::io::Result<Self> {
        // SAFETY: sigset_t/sigaction are plain data initialised before use; the handler only
        // stores to an atomic (async-signal-safe); all pointers are valid.
        unsafe {
            let mut set: libc::sigset_t = core::mem::zeroed();
            libc::sigemptyset(&mut set);
            libc::sigaddset(&mut set, libc::SIGTERM);
            libc::sigaddset(&mut set, libc::SIGINT);
            let mut action: libc::sigaction = core::mem::zeroed();
            action.sa_sigaction = record as extern "C" fn(libc::c_int) as usize;
            action.sa_flags = libc::SA_RESTART;
            libc::sigemptyset(&mut action.sa_mask);
            for sig in [libc::SIGTERM, libc::SIGINT] {
                if libc::sigaction(sig, &action, core::ptr::null_mut()) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
            }
            let rc = libc::pthread_sigmask(libc::SIG_BLOCK, &set, core::ptr::null_mut());
            if rc != 0 {
                return Err(std::io::Error::from_raw_os_error(rc));
            }
            Ok(Self { set })
        }
    }

    /// Wait up to `timeout` for one of the signals; returns its number.
    pub fn wait(&self, timeout: Duration) -> Option<i32> {
        let ts = libc::timespec {
            tv_sec: timeout.as_secs() as libc::time_t,
            tv_nsec: timeout.subsec_nanos() as libc::c_long,
        };
        // SAFETY: valid set and timespec; the siginfo pointer may be null.
        let sig = unsafe { libc::sigtimedwait(&self.set, core::ptr::null_mut(), &ts) };
        if sig > 0 {
            return Some(sig);
        }
        match PENDING.swap(0, Relaxed) {
            0 => None,
            s => Some(s),
        }
    }
}
