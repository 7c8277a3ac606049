//! SIGTERM/SIGINT as synchronous events: blocked in every thread, collected with
//! `sigtimedwait` by the supervisor.
//!
//! Call [`TerminationSignals::block`] before any thread is spawned (threads inherit the mask),
//! so no thread is interrupted by a handler and the loop never sees a signal. Cold path only.

use std::time::Duration;

/// The blocked set {SIGTERM, SIGINT}.
pub struct TerminationSignals {
    set: libc::sigset_t,
}

impl TerminationSignals {
    /// Block SIGTERM and SIGINT in the calling thread (and every thread it spawns later).
    pub fn block() -> std::io::Result<Self> {
        // SAFETY: sigset_t is plain data initialised by sigemptyset; pthread_sigmask gets valid
        // pointers.
        unsafe {
            let mut set: libc::sigset_t = core::mem::zeroed();
            libc::sigemptyset(&mut set);
            libc::sigaddset(&mut set, libc::SIGTERM);
            libc::sigaddset(&mut set, libc::SIGINT);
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
        (sig > 0).then_some(sig)
    }
}
