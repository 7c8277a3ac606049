//! Real-time set-up: SCHED_FIFO priority, CPU affinity, `mlockall`, stack prefaulting.
//!
//! Each call reports the `errno` of a refusal instead of failing the daemon; the caller logs
//! one clear line per refusal and runs on (DESIGN.md §6). Cold path only.

use std::fmt;

/// A setting the OS refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RtSetting {
    /// `pthread_setschedparam(SCHED_FIFO, priority)`.
    SchedFifo {
        /// Requested priority.
        priority: i32,
    },
    /// `sched_setaffinity`.
    Affinity,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`.
    MlockAll,
}

/// A refusal: which setting and the OS error number.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RtRefusal {
    /// The setting.
    pub setting: RtSetting,
    /// `errno`.
    pub errno: i32,
}

impl fmt::Display for RtRefusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let err = std::io::Error::from_raw_os_error(self.errno);
        match self.setting {
            RtSetting::SchedFifo { priority } => write!(
                f,
                "SCHED_FIFO priority {priority} refused ({err}); running with normal scheduling \
                 (needs CAP_SYS_NICE or LimitRTPRIO)"
            ),
            RtSetting::Affinity => write!(f, "CPU affinity refused ({err}); running unpinned"),
            RtSetting::MlockAll => write!(
                f,
                "mlockall refused ({err}); running with pageable memory \
                 (needs CAP_IPC_LOCK or LimitMEMLOCK=infinity)"
            ),
        }
    }
}

fn last_errno() -> i32 {
    std::io::Error::last_os_error().raw_os_error().unwrap_or(0)
}

/// Lock all current and future pages of the process.
pub fn lock_memory() -> Result<(), RtRefusal> {
    // SAFETY: plain syscall without pointers.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
        Ok(())
    } else {
        Err(RtRefusal {
            setting: RtSetting::MlockAll,
            errno: last_errno(),
        })
    }
}

/// Pin the calling thread to `cpus`.
pub fn pin_current_thread(cpus: &[usize]) -> Result<(), RtRefusal> {
    // SAFETY: cpu_set_t is plain data; zeroed is the empty set.
    let mut set: libc::cpu_set_t = unsafe { core::mem::zeroed() };
    for &c in cpus {
        // SAFETY: c < CPU_SETSIZE is checked by the config validation; CPU_SET checks again.
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    // SAFETY: pid 0 = calling thread; `set` is a valid cpu_set_t of the given size.
    let rc = unsafe { libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set) };
    if rc == 0 {
        Ok(())
    } else {
        Err(RtRefusal {
            setting: RtSetting::Affinity,
            errno: last_errno(),
        })
    }
}

/// Put the calling thread under SCHED_FIFO with `priority`.
pub fn set_current_thread_fifo(priority: i32) -> Result<(), RtRefusal> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: pthread_self is always valid; `param` is a valid sched_param.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(RtRefusal {
            setting: RtSetting::SchedFifo { priority },
            errno: rc,
        })
    }
}

/// Touch `bytes` of stack so that the loop never page-faults on it later.
#[inline(never)]
pub fn prefault_stack(bytes: usize) {
    const CHUNK: usize = 16 * 1024;
    fn touch(depth: usize) {
        let mut buf = [0u8; CHUNK];
        std::hint::black_box(&mut buf);
        if depth > 1 {
            touch(depth - 1);
        }
    }
    touch(bytes.div_ceil(CHUNK).max(1));
}

/// Set this thread's timer slack to 1 ns (PR_SET_TIMERSLACK). Normal (SCHED_OTHER) threads
/// get 50 µs of slack by default, which the kernel may add to every absolute-deadline sleep;
/// SCHED_FIFO threads have none. Cheap; harmless when the thread is real-time anyway.
pub fn minimize_timer_slack() -> bool {
    // SAFETY: prctl with PR_SET_TIMERSLACK takes one integer argument and affects only the
    // calling thread.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) == 0 }
}
