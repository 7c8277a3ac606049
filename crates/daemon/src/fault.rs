//! Test-only fault injection into the daemon's threads (cargo feature `fault-injection`).
//!
//! **Not in the service.** This module exists only when the feature is on. The root package
//! enables it through its `[dev-dependencies]` (cargo's resolver 2 unifies dev-dependency
//! features only into builds that build tests: `cargo test`, `cargo clippy --all-targets`), so
//! the `motiongen` binary the e2e tests spawn has it and the binary of `cargo build --release`,
//! `cargo install` and the install script has not. A feature rather than an environment
//! variable in every build: the service's threads then carry no check at all, not even a
//! branch; a feature rather than `cfg(test)`: the e2e tests need it in a separate binary.
//!
//! **How a test arms it.** `MOTIONGEN_FAULT=<action>:<thread>:<ms>` in the daemon's
//! environment, read once when [`crate::Daemon`] has started ([`arm_from_env`]): `<ms>` after
//! that, the first pass of `<thread>` (`loop`, `publisher`, `telemetry`, `jobs`) past the time
//! `panic`s (message `injected fault: panic on the <thread> thread`), `stall`s (sleeps for
//! ever, its heartbeat stops) or `end`s (returns from its body as if it had finished).
//! Each thread calls [`hit`] once per pass; unarmed, that is one atomic load.

use crate::supervise::ThreadKind;
use std::sync::OnceLock;

/// What the injected fault does to its thread.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    /// `panic!` on the thread.
    Panic,
    /// Sleep for ever: the thread is alive but its heartbeat stops.
    Stall,
    /// Return from the thread's body.
    End,
}

/// One armed fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fault {
    /// What it does.
    pub action: Action,
    /// On which thread.
    pub thread: ThreadKind,
    /// From when (CLOCK_MONOTONIC ns).
    pub at_ns: u64,
}

/// Why `MOTIONGEN_FAULT` was not understood.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParseError {
    /// Not `<action>:<thread>:<ms>`.
    Form,
    /// Unknown action.
    Action,
    /// Unknown thread.
    Thread,
    /// `<ms>` is not a number.
    Delay,
}

static FAULT: OnceLock<Fault> = OnceLock::new();

/// Parse `<action>:<thread>:<ms>` relative to `now_ns`.
pub fn parse(spec: &str, now_ns: u64) -> Result<Fault, ParseError> {
    let mut it = spec.trim().split(':');
    let (Some(a), Some(t), Some(ms), None) = (it.next(), it.next(), it.next(), it.next()) else {
        return Err(ParseError::Form);
    };
    let action = match a {
        "panic" => Action::Panic,
        "stall" => Action::Stall,
        "end" => Action::End,
        _ => return Err(ParseError::Action),
    };
    let thread = ThreadKind::ALL
        .into_iter()
        .find(|k| k.name() == t)
        .ok_or(ParseError::Thread)?;
    let ms: u64 = ms.parse().map_err(|_| ParseError::Delay)?;
    Ok(Fault {
        action,
        thread,
        at_ns: now_ns.saturating_add(ms.saturating_mul(1_000_000)),
    })
}

/// Arm the fault of `$MOTIONGEN_FAULT`, if set (once per process; later calls do nothing).
pub fn arm_from_env() {
    let Ok(spec) = std::env::var("MOTIONGEN_FAULT") else {
        return;
    };
    match parse(&spec, crate::clock::monotonic_ns()) {
        Ok(f) => {
            if FAULT.set(f).is_ok() {
                tracing::warn!(fault = %spec, "test fault injection armed");
            }
        }
        Err(e) => tracing::error!(fault = %spec, error = ?e, "MOTIONGEN_FAULT not understood"),
    }
}

/// Called once per pass of `thread` at `now_ns`: performs the armed fault once its time has
/// come (a panic or a stall does not return); `true` = the thread is to end now.
#[inline]
pub fn hit(thread: ThreadKind, now_ns: u64) -> bool {
    let Some(f) = FAULT.get() else {
        return false;
    };
    if f.thread != thread || now_ns < f.at_ns {
        return false;
    }
    match f.action {
        Action::Panic => panic!("injected fault: panic on the {} thread", thread.name()),
        Action::Stall => loop {
            std::thread::sleep(std::time::Duration::from_secs(3600));
        },
        Action::End => true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_or_are_refused_by_reason() {
        assert_eq!(
            parse("panic:loop:500", 1),
            Ok(Fault {
                action: Action::Panic,
                thread: ThreadKind::Loop,
                at_ns: 500_000_001
            })
        );
        assert_eq!(
            parse("stall:jobs:0", 0).map(|f| f.action),
            Ok(Action::Stall)
        );
        assert_eq!(parse("end:publisher", 0), Err(ParseError::Form));
        assert_eq!(parse("boom:loop:1", 0), Err(ParseError::Action));
        assert_eq!(parse("end:main:1", 0), Err(ParseError::Thread));
        assert_eq!(parse("end:telemetry:x", 0), Err(ParseError::Delay));
    }
}
