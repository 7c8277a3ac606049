//! The daemon's typed configuration: the raw TOML sections (serde, `deny_unknown_fields`, the
//! unit in every field name) and the validated [`DaemonConfig`] the daemon runs on.
//!
//! Only the daemon's own settings live here (service prefix, loop timing, RT settings,
//! telemetry). Robot model, controller gains and limits belong to the control crate's config
//! and are composed with this one by the binary. Errors name the file, line, column and field.
//! Cold path only: nothing here is used by the loop thread.

use serde::Deserialize;
use std::path::{Path, PathBuf};

/// What the loop does when it wakes up one or more whole periods late.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OverrunPolicy {
    /// Jump to the newest period; the periods in between are skipped and counted.
    Skip,
    /// Execute the late periods back-to-back without sleeping, at most `max_cycles` of them;
    /// anything beyond is skipped and counted.
    CatchUp {
        /// Cap on late periods executed back-to-back.
        max_cycles: u64,
    },
}

/// Timing and queue settings of the loop thread.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LoopConfig {
    /// Period, ns.
    pub period_ns: u64,
    /// Behaviour when a whole period was missed.
    pub overrun_policy: OverrunPolicy,
    /// An overrun whose wake-up latency exceeded this is attributed to the wake-up, else to
    /// compute, ns.
    pub wakeup_budget_ns: u64,
    /// No new setpoint for this long while tracking → controlled stop, ns.
    pub setpoint_timeout_ns: u64,
    /// Upper bound of controlled-stop cycles on shutdown before the loop exits anyway.
    pub max_stop_cycles: u64,
    /// Capacity of the loop → publisher hand-off queue (commands).
    pub command_queue_capacity: usize,
    /// Capacity of the loop → telemetry log-event queue.
    pub log_queue_capacity: usize,
}

/// Real-time settings; each one refused by the OS is logged once and the daemon runs on.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RtConfig {
    /// SCHED_FIFO priority of the loop thread (1..=99); `None` = normal scheduling.
    pub loop_priority: Option<i32>,
    /// SCHED_FIFO priority of the command publisher thread; `None` = normal scheduling.
    pub publisher_priority: Option<i32>,
    /// CPUs the loop thread is pinned to; empty = no pinning.
    pub loop_cpus: Vec<usize>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` at start-up.
    pub mlockall: bool,
}

/// Status publishing and logging.
#[derive(Clone, Debug, PartialEq)]
pub struct TelemetryConfig {
    /// Status records per second.
    pub status_rate_hz: f64,
}

/// The validated daemon configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct DaemonConfig {
    /// Prefix of the service names, e.g. `motiongen/hexapod`.
    pub service_prefix: String,
    /// Loop settings.
    pub loop_: LoopConfig,
    /// RT settings.
    pub rt: RtConfig,
    /// Telemetry settings.
    pub telemetry: TelemetryConfig,
    /// What the `{prefix}/robot_info` service publishes (set by the application from its robot
    /// file; `None`: the service is not offered). Boxed: 2 KB.
    pub robot_info: Option<Box<motiongen_ipc::RobotInfo>>,
}

impl Default for DaemonConfig {
    /// 1 ms period, catch-up policy (at most 10 late periods back-to-back), 200 µs wake-up budget, 50 ms setpoint timeout, no RT requests.
    fn default() -> Self {
        Self {
            service_prefix: "motiongen/default".into(),
            loop_: LoopConfig {
                period_ns: 1_000_000,
                overrun_policy: OverrunPolicy::CatchUp { max_cycles: 10 },
                wakeup_budget_ns: 200_000,
                setpoint_timeout_ns: 50_000_000,
                max_stop_cycles: 10_000,
                command_queue_capacity: 64,
                log_queue_capacity: 1024,
            },
            rt: RtConfig {
                loop_priority: None,
                publisher_priority: None,
                loop_cpus: Vec::new(),
                mlockall: false,
            },
            telemetry: TelemetryConfig {
                status_rate_hz: 10.0,
            },
            robot_info: None,
        }
    }
}

/// Largest `[loop] setpoint_timeout_ms`: how long a silent track stream is still followed
/// (extrapolated, then slowed) before the controlled stop.
pub const MAX_SETPOINT_TIMEOUT_MS: u64 = 1_000;
/// Largest `[loop] max_catch_up_cycles`.
pub const MAX_CATCH_UP_CYCLES: u64 = 1_000;
/// Longest controlled stop at shutdown, `max_stop_cycles` × period, ms: below the shipped
/// unit's `TimeoutStopSec=30s`, after which systemd sends SIGKILL (docs/systemd.md).
pub const MAX_STOP_TIME_MS: u64 = 25_000;

/// Raw `[service]` section.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawService {
    /// Service-name prefix.
    pub prefix: String,
}

/// Raw `[loop]` section.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLoop {
    /// Period, µs (default 1000).
    pub period_us: Option<u64>,
    /// `"catch-up"` (default) or `"skip"`.
    pub overrun_policy: Option<String>,
    /// Cap for `"catch-up"` (default 10).
    pub max_catch_up_cycles: Option<u64>,
    /// Wake-up budget for overrun attribution, µs (default 200).
    pub wakeup_budget_us: Option<u64>,
    /// Stale-stream timeout, ms (default 50).
    pub setpoint_timeout_ms: Option<u64>,
    /// Controlled-stop cycles on shutdown, at most (default 10000).
    pub max_stop_cycles: Option<u64>,
    /// Hand-off queue capacity, commands (default 64).
    pub command_queue_capacity: Option<usize>,
    /// Log-event queue capacity (default 1024).
    pub log_queue_capacity: Option<usize>,
}

/// Raw `[rt]` section.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawRt {
    /// SCHED_FIFO priority of the loop thread, 1..=99; 0 or absent = normal scheduling.
    pub loop_priority: Option<i32>,
    /// SCHED_FIFO priority of the publisher thread, 1..=99; 0 or absent = normal scheduling.
    pub publisher_priority: Option<i32>,
    /// CPUs for the loop thread.
    pub loop_cpus: Option<Vec<usize>>,
    /// Lock all memory (default false).
    pub mlockall: Option<bool>,
}

/// Raw `[telemetry]` section.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawTelemetry {
    /// Status records per second (default 10).
    pub status_rate_hz: Option<f64>,
}

/// The daemon's sections of the config file. The binary may embed it (`#[serde(flatten)]`
/// is not compatible with `deny_unknown_fields`; embed the sections by name instead).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawDaemonConfig {
    /// `[service]`.
    pub service: RawService,
    /// `[loop]`.
    #[serde(rename = "loop")]
    pub loop_: Option<RawLoop>,
    /// `[rt]`.
    pub rt: Option<RawRt>,
    /// `[telemetry]`.
    pub telemetry: Option<RawTelemetry>,
}

/// A config error with its location.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// TOML syntax or schema error.
    #[error("{path}:{line}:{column}: {message}")]
    Parse {
        /// File.
        path: PathBuf,
        /// 1-based line (0 if unknown).
        line: usize,
        /// 1-based column (0 if unknown).
        column: usize,
        /// toml's message (names the field).
        message: String,
    },
    /// A value out of range.
    #[error("{path}: field `{field}`: {message}")]
    Invalid {
        /// File.
        path: PathBuf,
        /// Dotted field name.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    (line, column)
}

/// Parse and validate `text` (read from `path`, used in messages).
pub fn parse(text: &str, path: &Path) -> Result<DaemonConfig, ConfigError> {
    let raw: RawDaemonConfig = toml::from_str(text).map_err(|e| {
        let (line, column) = e.span().map_or((0, 0), |s| line_col(text, s.start));
        ConfigError::Parse {
            path: path.to_owned(),
            line,
            column,
            message: e.message().to_owned(),
        }
    })?;
    validate(raw, path)
}

/// Read, parse and validate a file.
pub fn load(path: &Path) -> Result<DaemonConfig, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.to_owned(),
        source,
    })?;
    parse(&text, path)
}

/// Turn the raw sections into a [`DaemonConfig`], checking every range.
pub fn validate(raw: RawDaemonConfig, path: &Path) -> Result<DaemonConfig, ConfigError> {
    let bad = |field: &'static str, message: String| ConfigError::Invalid {
        path: path.to_owned(),
        field,
        message,
    };
    let mut cfg = DaemonConfig::default();
    motiongen_ipc::ServiceNames::new(&raw.service.prefix)
        .map_err(|e| bad("service.prefix", e.to_string()))?;
    cfg.service_prefix = raw.service.prefix;

    if let Some(l) = raw.loop_ {
        let c = &mut cfg.loop_;
        if let Some(us) = l.period_us {
            if !(100..=100_000).contains(&us) {
                return Err(bad("loop.period_us", format!("{us} not in 100..=100000")));
            }
            c.period_ns = us * 1000;
        }
        let period_us = c.period_ns / 1000;
        let cap = l.max_catch_up_cycles.unwrap_or(10);
        if cap > MAX_CATCH_UP_CYCLES {
            return Err(bad(
                "loop.max_catch_up_cycles",
                format!("{cap} not in 0..={MAX_CATCH_UP_CYCLES}"),
            ));
        }
        c.overrun_policy = match l.overrun_policy.as_deref() {
            Some("skip") => OverrunPolicy::Skip,
            None | Some("catch-up") => OverrunPolicy::CatchUp { max_cycles: cap },
            Some(other) => {
                return Err(bad(
                    "loop.overrun_policy",
                    format!("{other:?}: expected \"skip\" or \"catch-up\""),
                ))
            }
        };
        if let Some(us) = l.wakeup_budget_us {
            // Compared before it is scaled: a huge value must not wrap into range.
            if us >= period_us {
                return Err(bad(
                    "loop.wakeup_budget_us",
                    format!("{us} must be shorter than the period ({period_us} us)"),
                ));
            }
            c.wakeup_budget_ns = us * 1000;
        }
        if c.wakeup_budget_ns >= c.period_ns {
            return Err(bad(
                "loop.wakeup_budget_us",
                "must be shorter than the period".into(),
            ));
        }
        if let Some(ms) = l.setpoint_timeout_ms {
            if ms > MAX_SETPOINT_TIMEOUT_MS {
                return Err(bad(
                    "loop.setpoint_timeout_ms",
                    format!("{ms} not in 2 periods..={MAX_SETPOINT_TIMEOUT_MS} ms"),
                ));
            }
            c.setpoint_timeout_ns = ms * 1_000_000;
        }
        if c.setpoint_timeout_ns < 2 * c.period_ns {
            return Err(bad(
                "loop.setpoint_timeout_ms",
                "must be at least two periods".into(),
            ));
        }
        if let Some(n) = l.max_stop_cycles {
            let max = MAX_STOP_TIME_MS * 1000 / period_us.max(1);
            if !(1..=max).contains(&n) {
                return Err(bad(
                    "loop.max_stop_cycles",
                    format!(
                        "{n} not in 1..={max} (at most {MAX_STOP_TIME_MS} ms of controlled stop at this period)"
                    ),
                ));
            }
            c.max_stop_cycles = n;
        }
        if let Some(n) = l.command_queue_capacity {
            if !(2..=4096).contains(&n) {
                return Err(bad(
                    "loop.command_queue_capacity",
                    format!("{n} not in 2..=4096"),
                ));
            }
            c.command_queue_capacity = n;
        }
        if let Some(n) = l.log_queue_capacity {
            if !(16..=1 << 20).contains(&n) {
                return Err(bad(
                    "loop.log_queue_capacity",
                    format!("{n} not in 16..=1048576"),
                ));
            }
            c.log_queue_capacity = n;
        }
    }
    // The default stop bound must fit a period set without `max_stop_cycles`.
    if cfg.loop_.max_stop_cycles * (cfg.loop_.period_ns / 1000) > MAX_STOP_TIME_MS * 1000 {
        return Err(bad(
            "loop.max_stop_cycles",
            format!(
                "{} cycles of {} us exceed {MAX_STOP_TIME_MS} ms of controlled stop: set it lower",
                cfg.loop_.max_stop_cycles,
                cfg.loop_.period_ns / 1000
            ),
        ));
    }
    if let Some(r) = raw.rt {
        let prio = |field: &'static str, p: Option<i32>| match p {
            None | Some(0) => Ok(None),
            Some(p @ 1..=99) => Ok(Some(p)),
            Some(p) => Err(bad(field, format!("{p} not in 0..=99"))),
        };
        cfg.rt.loop_priority = prio("rt.loop_priority", r.loop_priority)?;
        cfg.rt.publisher_priority = prio("rt.publisher_priority", r.publisher_priority)?;
        cfg.rt.loop_cpus = r.loop_cpus.unwrap_or_default();
        if let Some(&c) = cfg
            .rt
            .loop_cpus
            .iter()
            .find(|&&c| c >= libc::CPU_SETSIZE as usize)
        {
            return Err(bad("rt.loop_cpus", format!("CPU {c} out of range")));
        }
        cfg.rt.mlockall = r.mlockall.unwrap_or(false);
    }
    if let Some(t) = raw.telemetry {
        if let Some(hz) = t.status_rate_hz {
            if !(hz.is_finite() && (0.1..=1000.0).contains(&hz)) {
                return Err(bad(
                    "telemetry.status_rate_hz",
                    format!("{hz} not in 0.1..=1000"),
                ));
            }
            cfg.telemetry.status_rate_hz = hz;
        }
    }
    Ok(cfg)
}

#[cfg(test)]
mod tests {
    use super::*;

    const FULL: &str = r#"
[service]
prefix = "motiongen/hexapod"

[loop]
period_us = 1000
overrun_policy = "catch-up"
max_catch_up_cycles = 3
wakeup_budget_us = 150
setpoint_timeout_ms = 40
max_stop_cycles = 2000
command_queue_capacity = 32
log_queue_capacity = 256

[rt]
loop_priority = 80
publisher_priority = 70
loop_cpus = [1]
mlockall = true

[telemetry]
status_rate_hz = 20.0
"#;

    #[test]
    fn a_full_file_parses() {
        let c = parse(FULL, Path::new("motiongen.toml")).unwrap();
        assert_eq!(c.service_prefix, "motiongen/hexapod");
        assert_eq!(
            c.loop_.overrun_policy,
            OverrunPolicy::CatchUp { max_cycles: 3 }
        );
        assert_eq!(c.loop_.setpoint_timeout_ns, 40_000_000);
        assert_eq!(c.rt.loop_priority, Some(80));
        assert_eq!(c.rt.loop_cpus, vec![1]);
        assert_eq!(c.telemetry.status_rate_hz, 20.0);
    }

    #[test]
    fn unknown_field_reports_file_line_and_field() {
        let text = "[service]\nprefix = \"a\"\n[loop]\nperiod_ms = 1\n";
        let e = parse(text, Path::new("x.toml")).unwrap_err().to_string();
        assert!(e.starts_with("x.toml:4:"), "{e}");
        assert!(e.contains("period_ms"), "{e}");
    }

    #[test]
    fn out_of_range_reports_the_field() {
        let text = "[service]\nprefix = \"a\"\n[rt]\nloop_priority = 120\n";
        let e = parse(text, Path::new("x.toml")).unwrap_err().to_string();
        assert!(e.contains("rt.loop_priority"), "{e}");
    }
}
