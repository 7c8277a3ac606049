//! motiongen-daemon: the real-time loop and everything around it.
//!
//! - [`rt_loop`]: the loop thread's steady state (allocation-, lock- and I/O-free).
//! - [`controller`]: the [`CycleController`] trait the motion controller implements.
//! - [`daemon`]: start-up, supervision, shutdown ([`Daemon`], [`run`]).
//! - [`publisher`], [`telemetry`]: the non-real-time threads that publish commands and status
//!   and turn log events into `tracing` lines.
//! - [`jobs`]: the non-real-time job thread (path-job requests, planning, hand-off to the loop).
//! - [`schedule`], [`clock`], [`histogram`], [`counters`], [`events`]: the loop's preallocated
//!   building blocks.
//! - [`config`], [`rt`], [`notify`], [`signals`], [`services`]: cold-path set-up.
//! - [`supervise`]: the threads' heartbeats, the watchdog rule and the service's panic hook;
//!   `fault` (feature `fault-injection`, tests only): faults injected into the threads.
//!
//! This crate knows nothing of kinematics: the math arrives through [`CycleController`].
//! See `crates/daemon/README.md` for the threading and publishing design and its measured cost.

pub mod clock;
pub mod config;
pub mod controller;
pub mod counters;
pub mod daemon;
pub mod error;
pub mod events;
#[cfg(feature = "fault-injection")]
pub mod fault;
pub mod histogram;
pub mod jobs;
pub mod notify;
pub mod publisher;
pub mod rt;
pub mod rt_loop;
pub mod schedule;
pub mod services;
pub mod signals;
pub mod supervise;
pub mod telemetry;

pub use config::DaemonConfig;
pub use controller::{
    CycleController, CycleInfo, JobAction, JobAnswer, JobProgress, PlanBox, StatusCode, StopStatus,
};
pub use daemon::{run, run_prepared, run_with_planner, Daemon, PrepareError, Shared, StartupWait};
pub use error::StartError;
pub use jobs::{JobContext, JobPlanner, Planned};
pub use supervise::ThreadKind;
