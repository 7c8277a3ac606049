//! `motiongen`: the command-line front end. One subcommand per user task, thin over the crates:
//! raw arguments (mm, deg) are validated and converted to SI here, at the edge, and everything
//! else is done by motiongen-kinematics / motiongen-control (and the daemon crate for `run`).

use clap::{Parser, Subcommand};
use motiongen::{cli_arm, cli_bench, cli_daemon, cli_drive, cli_offline, cli_soak};
use std::path::PathBuf;
use std::process::ExitCode;

mod cli_plan;

#[derive(Parser)]
#[command(
    name = "motiongen",
    version,
    about = "Real-time nullspace motion generation for task-redundant robots in pointing tasks"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Validate a robot model (and/or a daemon config) and print a summary.
    Check {
        /// Robot model file (TOML).
        #[arg(long)]
        robot: Option<PathBuf>,
        /// Daemon config file (TOML).
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Evaluate h = cond(J_x^-1) over phi_z at a task pose: minima, singularities, limits (arms:
    /// on the IK branch of --q0).
    Sweep {
        /// Robot model file.
        #[arg(long)]
        robot: PathBuf,
        /// Task pose x_mm,y_mm,z_mm,phix_deg,phiy_deg.
        #[arg(long, allow_hyphen_values = true)]
        pose: String,
        /// First phi_z, deg.
        #[arg(long, default_value_t = -180.0, allow_hyphen_values = true)]
        from: f64,
        /// Last phi_z, deg.
        #[arg(long, default_value_t = 180.0, allow_hyphen_values = true)]
        to: f64,
        /// Step, deg.
        #[arg(long, default_value_t = 0.1)]
        step: f64,
        /// Start joints q1,..,q6 in rad (serial arms: the IK branch the sweep follows).
        #[arg(long, allow_hyphen_values = true)]
        q0: Option<String>,
        /// Write every sample as CSV.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// Kinematics at one configuration: serial --q (rad), hexapod --pose (mm, deg).
    Kin {
        /// Robot model file.
        #[arg(long)]
        robot: PathBuf,
        /// Joint angles q1,..,q6 in rad (serial arms).
        #[arg(long, allow_hyphen_values = true)]
        q: Option<String>,
        /// Pose x_mm,y_mm,z_mm,phix_deg,phiy_deg,phiz_deg (hexapods).
        #[arg(long, allow_hyphen_values = true)]
        pose: Option<String>,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// Position-level IK with nullspace optimisation of phi_z (paper eq. 6).
    Ik {
        /// Robot model file.
        #[arg(long)]
        robot: PathBuf,
        /// Task pose x_mm,y_mm,z_mm,phix_deg,phiy_deg.
        #[arg(long, allow_hyphen_values = true)]
        pose: String,
        /// Start value of phi_z, deg.
        #[arg(long, allow_hyphen_values = true, default_value_t = 0.0)]
        phi_z_start: f64,
        /// Start joints q1,..,q6 in rad (serial arms: the IK branch to stay on).
        #[arg(long, allow_hyphen_values = true)]
        q0: Option<String>,
        /// newton (phi_z quotient, eq. 16/28) | newton-general (per joint, eq. 9/27) | search.
        #[arg(long, default_value = "newton")]
        method: String,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// Simulate a scenario offline with the real-time controller.
    Simulate {
        /// Scenario file (config/scenarios/*.toml).
        #[arg(long)]
        scenario: PathBuf,
        /// Run only this setting (default: all).
        #[arg(long)]
        setting: Option<String>,
        /// Per-sample CSV (with several settings: one file per setting, suffixed).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Plot h(t) and phi_z(t) as PNG.
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Machine-readable summary.
        #[arg(long)]
        json: bool,
        /// Plan each setting globally (start at its phi_z0) and run its controller on the plan,
        /// phi_z*(t) as the reference; printed beside the local run (`--plot` not supported).
        #[arg(long)]
        global: bool,
    },
    /// Run the real-time daemon (the systemd service's command).
    Run {
        /// Daemon config (config/motiongen.toml).
        #[arg(long)]
        config: PathBuf,
    },
    /// Print the daemon's status record.
    Status {
        /// Daemon config (for the service prefix); default: the embedded default.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Service prefix (overrides --config).
        #[arg(long)]
        prefix: Option<String>,
        /// A live one-screen view, refreshed twice a second (state, stream, deadline misses,
        /// latencies, phi_z, cond, joint-limit usage); Ctrl-C ends it.
        #[arg(long)]
        watch: bool,
        /// With --watch: stop after this many screens (default: until Ctrl-C).
        #[arg(long)]
        count: Option<u64>,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// Stream a scenario's task trajectory to the daemon at 1 kHz and check every answer.
    Stream {
        /// Scenario file.
        #[arg(long)]
        scenario: PathBuf,
        /// Accepted for symmetry with `simulate`; the daemon's gains come from its config.
        #[arg(long)]
        setting: Option<String>,
        /// Daemon config (for the service prefix).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Service prefix (overrides --config).
        #[arg(long)]
        prefix: Option<String>,
        /// Machine-readable summary.
        #[arg(long)]
        json: bool,
    },
    /// The main demo: daemon on the embedded Sec. 6.2 hexapod running the milling path as a path
    /// job (`--robot ur5`: the UR5 with a spindle streaming the bezel path of `bench step`).
    Demo {
        /// Robot: hexapod (the paper's, default) or ur5 (a 6R arm from its URDF).
        #[arg(long, default_value = "hexapod")]
        robot: String,
        /// Controller setting of Table 3 (set1..set4, ref).
        #[arg(long, default_value = "set2")]
        setting: String,
        /// Output folder for the plot.
        #[arg(long, default_value = "demo_out")]
        out: PathBuf,
        /// Keep the config's SCHED_FIFO / mlockall requests (needs privileges).
        #[arg(long)]
        rt: bool,
        /// Stream the 30 ms substitute path from this process instead of the path job.
        #[arg(long)]
        stream: bool,
    },
    /// The simulated drive beside a daemon (docs/ABI.md "Drive side"): follows the commands of
    /// the config's prefix, publishes ActuatorState every period on its joint-state service,
    /// checks every command, quick-stops by itself when commands stop or another daemon
    /// instance sends. SIGTERM/SIGINT: exit with its report.
    SimDrive {
        /// Daemon config (robot, service prefix, joint-state service, period).
        #[arg(long)]
        config: PathBuf,
        /// First-order lag per actuator, time constant in ms (0: ideal following, the default).
        #[arg(long)]
        tau_ms: Option<f64>,
        /// Quick stop after this long without a command, ms (default: the contract's 20 periods).
        #[arg(long)]
        timeout_ms: Option<f64>,
        /// Quick-stop deceleration as a fraction of each actuator's q-ddot limit (default 1).
        #[arg(long)]
        quick_stop_decel: Option<f64>,
        /// Start leg lengths (hexapod), mm: l1,..,l6 (default: the config's static pose).
        #[arg(long, allow_hyphen_values = true)]
        theta_mm: Option<String>,
        /// Start joints (arm), deg: q1,..,q6 (default: the config's joints_deg).
        #[arg(long, allow_hyphen_values = true)]
        q_deg: Option<String>,
        /// Exit by itself after this many seconds.
        #[arg(long)]
        duration_s: Option<f64>,
        /// Print the final report as one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Benchmarks (see BENCHMARKS.md).
    Bench {
        #[command(subcommand)]
        what: BenchCmd,
    },
    /// Fault soak (docs/faults.md): the seeded random-setpoint fuzz of the motion layer for N
    /// cycles, or with --kill-clients the real daemon with its client killed and restarted.
    Soak {
        /// Number of 1 ms cycles.
        #[arg(long, default_value_t = 1_000_000)]
        cycles: u64,
        /// Seed of the setpoint generator.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Run the real daemon and SIGKILL its client on average every K cycles.
        #[arg(long, value_name = "K")]
        kill_clients: Option<u64>,
        /// Run the real daemon beside `motiongen sim-drive` with a client streaming and running
        /// path jobs, SIGKILL the daemon on average every K of its commands and restart it as
        /// systemd would (docs/faults.md "Daemon restarts"); --cycles counts commands.
        #[arg(long, value_name = "K", conflicts_with = "kill_clients")]
        kill_daemon: Option<u64>,
        /// With --kill-daemon: delay between a kill and the restart, ms (the unit's RestartSec).
        #[arg(long, default_value_t = 1000)]
        restart_delay_ms: u64,
        /// With --kill-daemon: the simulated drive's command timeout, ms (the daemons run
        /// without SCHED_FIFO here, as `motiongen demo` without --rt).
        #[arg(long, default_value_t = motiongen::cli_daemon::DEMO_DRIVE_TIMEOUT_MS as u64)]
        drive_timeout_ms: u64,
        /// World: milling (the hexapod's rotation of worlds; the daemon soak: its default
        /// config) or ur5 (the 6R arm's config and blocks).
        #[arg(long, default_value = "milling")]
        world: String,
        /// Machine-readable report.
        #[arg(long)]
        json: bool,
    },
    /// The performance map of Fig. 5a over a trajectory scenario.
    Map {
        /// Scenario file with a multipoint task.
        #[arg(long)]
        scenario: PathBuf,
        /// phi_z resolution, deg.
        #[arg(long, default_value_t = 1.0)]
        phi_step: f64,
        /// Number of path samples (columns).
        #[arg(long, default_value_t = 1062)]
        samples: usize,
        /// CSV output (s, phi_z_deg, cond, violation).
        #[arg(long)]
        out: Option<PathBuf>,
        /// PNG output with the simulated phi_z(s) of every setting and the global plan's
        /// phi_z*(s) (`plan`, start free) drawn over it.
        #[arg(long)]
        png: Option<PathBuf>,
        /// Machine-readable summary.
        #[arg(long)]
        json: bool,
    },
    /// The global phi_z plan of a multipoint scenario: DP over the performance map, C2 phi_z*(t),
    /// time scaling, every 1 ms sample checked against the joint limits (motiongen-planning).
    Plan {
        /// Scenario file with a multipoint task.
        #[arg(long)]
        scenario: PathBuf,
        /// Fixed phi_z at the start, deg (default: the planner chooses it).
        #[arg(long, allow_hyphen_values = true)]
        start_phi_z: Option<f64>,
        /// CSV output, one row per 1 ms sample (t_s, s, phi_z_deg, cond, ...).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Machine-readable summary.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum BenchCmd {
    /// Per-step compute time over the whole milling trajectory (each setting), and the UR5.
    Step {
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// The motion layer's worst cycle (every fallback forced) beside the nominal one.
    Worst {
        /// Repetitions per state (30 states along the milling path).
        #[arg(long, default_value_t = 20)]
        reps: usize,
        /// Robot: hexapod (the default config on the milling path) or ur5 (the arm config on
        /// the UR5 path).
        #[arg(long, default_value = "hexapod")]
        robot: String,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// The daemon's whole cycle (the real loop on a simulated clock, in-process: intake,
    /// motion layer, step, gate, header, hand-off) beside the bare controller step over the
    /// 30 ms milling path, in alternating rounds.
    Cycle {
        /// Rounds (the loop over the whole path, then the step over it).
        #[arg(long, default_value_t = 2)]
        rounds: usize,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
    /// Wake-up latency and overruns of the real daemon loop (milling trajectory streamed by a
    /// client process) beside cyclictest with the same period, priority and CPU.
    Deadline {
        /// Duration of each side, s.
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// Put stress-ng on the other core.
        #[arg(long)]
        load: bool,
        /// SCHED_FIFO priority of both.
        #[arg(long, default_value_t = 80)]
        priority: i32,
        /// CPU of both.
        #[arg(long, default_value_t = 1)]
        cpu: usize,
        /// Measure the daemon at rest, then at rest while it plans the milling path as path
        /// jobs back to back (instead of streaming to it).
        #[arg(long)]
        plan: bool,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if !matches!(cli.cmd, Cmd::Run { .. }) {
        // A CLI tool piped into `head` should end quietly, not panic on EPIPE.
        // SAFETY: resetting a signal disposition to its default before any thread starts.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        }
    }
    // iceoryx2's own log: warnings such as "no config file, defaults used" are expected here
    // (motiongen configures every service itself); IOX2_LOG_LEVEL overrides.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let r = match cli.cmd {
        Cmd::Check { robot, config } => cli_offline::check(robot.as_deref(), config.as_deref()),
        Cmd::Sweep {
            robot,
            pose,
            from,
            to,
            step,
            q0,
            out,
            json,
        } => cli_offline::sweep(
            &robot,
            &pose,
            (from, to, step),
            q0.as_deref(),
            out.as_deref(),
            json,
        ),
        Cmd::Kin {
            robot,
            q,
            pose,
            json,
        } => cli_offline::kin(&robot, q.as_deref(), pose.as_deref(), json),
        Cmd::Ik {
            robot,
            pose,
            phi_z_start,
            q0,
            method,
            json,
        } => cli_offline::ik(&robot, &pose, phi_z_start, q0.as_deref(), &method, json),
        Cmd::Simulate {
            scenario,
            setting,
            out,
            plot: None,
            json,
            global: true,
        } => cli_plan::simulate_global(&scenario, setting.as_deref(), out.as_deref(), json),
        Cmd::Simulate { global: true, .. } => {
            Err("simulate --global: --plot is not supported".into())
        }
        Cmd::Simulate {
            scenario,
            setting,
            out,
            plot,
            json,
            global: false,
        } => cli_offline::simulate(
            &scenario,
            setting.as_deref(),
            out.as_deref(),
            plot.as_deref(),
            json,
        ),
        Cmd::Run { config } => cli_daemon::run(&config),
        Cmd::Status {
            config,
            prefix,
            watch,
            count,
            json,
        } => match (watch, json) {
            (true, false) => cli_daemon::watch(config.as_deref(), prefix.as_deref(), count),
            _ => cli_daemon::status(config.as_deref(), prefix.as_deref(), watch, json),
        },
        Cmd::Stream {
            scenario,
            setting: _,
            config,
            prefix,
            json,
        } => cli_daemon::stream(&scenario, config.as_deref(), prefix.as_deref(), json),
        Cmd::Demo {
            robot,
            setting,
            out,
            rt,
            stream,
        } => match robot.as_str() {
            "hexapod" => cli_daemon::demo(&setting, &out, rt, stream),
            "ur5" => cli_arm::demo_arm(&out, rt),
            o => Err(format!("--robot: expected hexapod or ur5, got '{o}'")),
        },
        Cmd::SimDrive {
            config,
            tau_ms,
            timeout_ms,
            quick_stop_decel,
            theta_mm,
            q_deg,
            duration_s,
            json,
        } => cli_drive::sim_drive(&cli_drive::DriveArgs {
            config: &config,
            tau_ms,
            timeout_ms,
            quick_stop_fraction: quick_stop_decel,
            theta_mm: theta_mm.as_deref(),
            q_deg: q_deg.as_deref(),
            duration_s,
            json,
        }),
        Cmd::Bench { what } => match what {
            BenchCmd::Step { json } => cli_bench::bench_step(json),
            BenchCmd::Worst { reps, robot, json } => cli_daemon::bench_worst(reps, &robot, json),
            BenchCmd::Cycle { rounds, json } => cli_daemon::bench_cycle(rounds, json),
            BenchCmd::Deadline {
                seconds,
                load,
                priority,
                cpu,
                plan,
                json,
            } => {
                let opts = cli_bench::DeadlineOptions {
                    seconds,
                    load,
                    priority,
                    cpu,
                    workload: if plan {
                        cli_bench::DaemonWorkload::Plan
                    } else {
                        cli_bench::DaemonWorkload::Stream
                    },
                    ..Default::default()
                };
                cli_bench::bench_deadline_with(&opts, json, Some(&cli_daemon::deadline_daemon_side))
            }
        },
        Cmd::Soak {
            cycles,
            seed,
            kill_clients,
            kill_daemon,
            restart_delay_ms,
            drive_timeout_ms,
            world,
            json,
        } => match kill_daemon {
            Some(k) => cli_soak_restart(
                motiongen::soak_restart::RestartSoakOptions {
                    kill_every: k,
                    cycles,
                    seed,
                    restart_delay_ms,
                    drive_timeout_ms,
                    progress: !json,
                },
                &world,
                json,
            ),
            None => cli_soak::soak(cycles, seed, kill_clients, &world, json),
        },
        Cmd::Map {
            scenario,
            phi_step,
            samples,
            out,
            png,
            json,
        } => cli_offline::map(
            &scenario,
            phi_step,
            samples,
            out.as_deref(),
            png.as_deref(),
            json,
        ),
        Cmd::Plan {
            scenario,
            start_phi_z,
            out,
            json,
        } => cli_plan::plan(&scenario, start_phi_z, out.as_deref(), json),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("motiongen: error: {e}");
            ExitCode::from(2)
        }
    }
}

/// `motiongen soak --kill-daemon K`: run, print, fail on any problem.
fn cli_soak_restart(
    o: motiongen::soak_restart::RestartSoakOptions,
    world: &str,
    json: bool,
) -> Result<(), String> {
    if world != "milling" {
        return Err(format!(
            "--kill-daemon runs the hexapod's default config (--world milling), not '{world}'"
        ));
    }
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let r = motiongen::soak_restart::soak_restarts(&exe, o)?;
    if json {
        println!("{}", r.json());
    } else {
        println!(
            "{}",
            serde_json::to_string_pretty(&r.json()).unwrap_or_default()
        );
    }
    let p = r.problems();
    if p.is_empty() {
        Ok(())
    } else {
        Err(p.join("; "))
    }
}
