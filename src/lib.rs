//! The `motiongen` package: the binary's building blocks, public so that the integration tests
//! in `tests/` and the benchmarks can drive them. The robot math lives in the crates below
//! (`motiongen-kinematics`, `motiongen-control`); the loop in `motiongen-daemon`.
//!
//! - The motion layer (setpoint semantics, controlled stops, output gate) is `motiongen-motion`.
//! - [`app_config`]: the daemon configuration file, `motiongen.toml`.
//! - [`cli_offline`], [`cli_ik`], [`cli_daemon`], [`cli_arm`]: the subcommands (I/O at the edge).
//! - [`plot`]: PNG plots.
//! - [`joint_state`]: the robot's measured state at start-up (at rest); [`sim_drive`] and
//!   [`cli_drive`]: the simulated drive (`motiongen sim-drive`); [`soak_restart`]: the daemon
//!   killed and restarted beside it (`motiongen soak --kill-daemon`).

pub mod app_config;
pub mod cli_arm;
pub mod cli_bench;
pub mod cli_daemon;
pub mod cli_drive;
pub mod cli_ik;
pub mod cli_offline;
pub mod cli_soak;
pub mod job_planner;
pub mod joint_state;
pub mod plot;
pub mod sim_drive;
pub mod soak_restart;
