//! motiongen-control: position-level IK, trajectory IK, the nullspace controller, limit
//! handling and task-trajectory generation.
//!
//! This crate owns the preallocated workspaces the real-time loop steps on; everything is sized
//! at construction and the hot-path calls do not allocate. It does no I/O (no files, sockets,
//! clocks, threads or logging): those belong to the daemon.

pub mod analysis;
mod interval;
pub mod nullspace;
pub mod pose_opt;
pub mod scenario;
pub mod serial_controller;
pub mod trajectory;
