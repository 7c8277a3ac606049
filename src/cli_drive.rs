//! `motiongen sim-drive --config FILE`: the simulated drive beside a daemon (DESIGN.md §9, "the
//! drive side stops by itself"; docs/ABI.md "Drive side"). Arguments in mm/deg/ms are
//! converted to SI here; the drive itself is [`crate::sim_drive`]. SIGTERM or SIGINT end it
//! with its report (text, or one JSON object with `--json`). A simulation: never part of the
//! service.

use crate::app_config::{self, DaemonModel};
use crate::cli_offline::CliResult;
use crate::sim_drive::{self, DriveOptions, Follow};
use std::path::Path;
use std::time::{Duration, Instant};

/// The raw options of `motiongen sim-drive`.
pub struct DriveArgs<'a> {
    /// Daemon config (robot, prefix, joint-state service, period).
    pub config: &'a Path,
    /// First-order time constant per actuator, ms (0 or absent: ideal following).
    pub tau_ms: Option<f64>,
    /// Quick stop after this long without a command, ms (absent: the contract's).
    pub timeout_ms: Option<f64>,
    /// Quick-stop deceleration, fraction of q̈_max (absent: the contract's).
    pub quick_stop_fraction: Option<f64>,
    /// Start leg lengths, mm (a hexapod).
    pub theta_mm: Option<&'a str>,
    /// Start joints, deg (an arm).
    pub q_deg: Option<&'a str>,
    /// Stop by itself after this long, s.
    pub duration_s: Option<f64>,
    /// One JSON object at exit.
    pub json: bool,
}

fn six(s: &str, what: &str) -> Result<[f64; 6], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("{what}: {e}"))?;
    let a: [f64; 6] = v
        .try_into()
        .map_err(|_| format!("{what}: expected 6 comma-separated values"))?;
    if a.iter().any(|x| !x.is_finite()) {
        return Err(format!("{what}: values must be finite"));
    }
    Ok(a)
}

/// `motiongen sim-drive`.
pub fn sim_drive(a: &DriveArgs) -> CliResult {
    let cfg = app_config::load(a.config)?;
    let dt = cfg.daemon.loop_.period_ns as f64 * 1e-9;
    let mut opts = DriveOptions::contract(dt);
    if let Some(t) = a.tau_ms {
        if !(t.is_finite() && t >= 0.0) {
            return Err(format!("--tau-ms: must be >= 0 (got {t})"));
        }
        if t > 0.0 {
            opts.follow = Follow::FirstOrder { tau_s: t * 1e-3 };
        }
    }
    if let Some(t) = a.timeout_ms {
        if !(t.is_finite() && t * 1e-3 >= dt && t <= 600_000.0) {
            return Err(format!(
                "--timeout-ms: must be one period to 600000 ms (got {t})"
            ));
        }
        opts.timeout_ns = (t * 1e6).round() as u64;
    }
    if let Some(f) = a.quick_stop_fraction {
        if !(f > 0.0 && f <= 1.0) {
            return Err(format!("--quick-stop-decel: must be in (0, 1] (got {f})"));
        }
        opts.quick_stop_fraction = f;
    }
    let lim = sim_drive::DriveLimits::of(&cfg);
    let theta0 = match (&cfg.model, a.theta_mm, a.q_deg) {
        (DaemonModel::Hexapod(_), Some(t), None) => six(t, "--theta-mm")?.map(|x| x * 1e-3),
        (DaemonModel::Arm { .. }, None, Some(q)) => six(q, "--q-deg")?.map(|x| x.to_radians()),
        (_, None, None) => sim_drive::initial_theta(&cfg)?,
        (DaemonModel::Hexapod(_), _, _) => {
            return Err("a hexapod's drive starts from --theta-mm (leg lengths)".into())
        }
        (DaemonModel::Arm { .. }, _, _) => {
            return Err("an arm's drive starts from --q-deg (joint angles)".into())
        }
    };
    if (0..6).any(|i| theta0[i] < lim.q_min[i] || theta0[i] > lim.q_max[i]) {
        return Err(format!(
            "start positions {theta0:?} outside the actuators' limits {:?} .. {:?}",
            lim.q_min, lim.q_max
        ));
    }
    let signals =
        motiongen_daemon::signals::TerminationSignals::block().map_err(|e| e.to_string())?;
    let t0 = Instant::now();
    let until = a.duration_s.map(Duration::from_secs_f64);
    let service = sim_drive::joint_state_service(&cfg);
    let json = a.json;
    let report = sim_drive::run(
        &cfg,
        opts,
        theta0,
        &mut || signals.wait(Duration::ZERO).is_some() || until.is_some_and(|u| t0.elapsed() >= u),
        &mut || {
            if !json {
                println!(
                    "sim-drive: publishing '{service}' every {:.3} ms, following '{}/command' ({}; quick stop after {:.1} ms at {} of qdd_max)",
                    dt * 1e3,
                    cfg.daemon.service_prefix,
                    match opts.follow {
                        Follow::Ideal => "ideal".to_string(),
                        Follow::FirstOrder { tau_s } => format!("first order, tau {:.1} ms", tau_s * 1e3),
                    },
                    opts.timeout_ns as f64 * 1e-6,
                    opts.quick_stop_fraction
                );
            }
        },
    )?;
    if a.json {
        println!("{}", report.json());
    } else {
        println!("{}", report.line());
    }
    Ok(())
}
