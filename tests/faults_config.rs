//! Issue 6, invalid configuration: `motiongen check --config F` and `motiongen run --config F`
//! refuse it before anything starts, exit non-zero (2) and name the file, the line and the
//! field. Cases: unknown key, a key with the wrong unit suffix, a value with a unit string,
//! negative gain, unreachable initial pose, bad robot geometry; for the arm config (issue 12):
//! no start joints, a start pose besides them, a start joint outside its limits, a singular
//! start, and start joints given to a hexapod; values out of range (issue 25): a setpoint
//! timeout above 1 s or one that would wrap when scaled, a wake-up budget that would wrap, a
//! period below 100 µs, a catch-up cap, a controlled stop longer than the unit's stop timeout,
//! a status rate, a planning bound above MAX_JOB_PLANNING_MS.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_motiongen");
const CONFIG: &str = include_str!("../config/motiongen.toml");
const ROBOT: &str = include_str!("../config/robots/hexapod_icinco2021_traj.toml");
const ARM_CONFIG: &str = include_str!("../config/motiongen_ur5.toml");
const ARM_ROBOT: &str = include_str!("../config/robots/ur5_spindle.toml");
const ARM_URDF: &str = include_str!("../config/robots/ur5.urdf");

struct Dir(PathBuf);

impl Dir {
    fn new(tag: &str) -> Self {
        let d = std::env::temp_dir().join(format!(
            "motiongen-faults-config-{tag}-{}",
            std::process::id()
        ));
        std::fs::create_dir_all(d.join("robots")).unwrap();
        std::fs::write(d.join("robots/hexapod_icinco2021_traj.toml"), ROBOT).unwrap();
        std::fs::write(d.join("robots/ur5_spindle.toml"), ARM_ROBOT).unwrap();
        std::fs::write(d.join("robots/ur5.urdf"), ARM_URDF).unwrap();
        Self(d)
    }
}

impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Replace the first line starting with `from` (trimmed) by `to`.
fn edit(text: &str, from: &str, to: &str) -> String {
    let mut done = false;
    let out: Vec<String> = text
        .lines()
        .map(|l| {
            if !done && l.trim_start().starts_with(from) {
                done = true;
                to.to_string()
            } else {
                l.to_string()
            }
        })
        .collect();
    assert!(done, "no line starting with {from}");
    out.join("\n") + "\n"
}

fn line_of(text: &str, starts: &str) -> usize {
    text.lines()
        .position(|l| l.trim_start().starts_with(starts))
        .map(|i| i + 1)
        .unwrap()
}

/// Run `args` with a timeout; (exit code, stderr).
fn run(args: &[&str], cfg: &Path) -> (Option<i32>, String) {
    let mut child = Command::new(BIN)
        .args(args)
        .arg(cfg)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if t0.elapsed() > Duration::from_secs(20) {
            let _ = child.kill();
            panic!("{args:?} {} did not exit: it started?", cfg.display());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let out = child.wait_with_output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

struct Case {
    name: &'static str,
    /// File the message must name.
    file: PathBuf,
    /// `file:line` the message must contain.
    line: usize,
    /// Field the message must name, if the parser reports it (see docs/faults.md).
    field: &'static str,
    field_required: bool,
}

fn cases(d: &Dir) -> Vec<Case> {
    let mut v = Vec::new();
    let mut put = |name: &'static str, text: String, file: PathBuf, line: usize, field, req| {
        let p = d.0.join(format!("{name}.toml"));
        std::fs::write(&p, text).unwrap();
        let file = if file.as_os_str().is_empty() {
            p.clone()
        } else {
            file
        };
        v.push((
            p,
            Case {
                name,
                file,
                line,
                field,
                field_required: req,
            },
        ));
    };
    let t = edit(CONFIG, "k_v =", "k_v = 0.1\nfoo = 1");
    put(
        "unknown-key",
        t.clone(),
        PathBuf::new(),
        line_of(&t, "foo ="),
        "foo",
        true,
    );
    let t = edit(CONFIG, "v_max_mm_s =", "v_max_m_s = 0.1");
    put(
        "wrong-unit-key",
        t.clone(),
        PathBuf::new(),
        line_of(&t, "v_max_m_s"),
        "v_max_m_s",
        true,
    );
    let t = edit(
        CONFIG,
        "setpoint_timeout_ms =",
        "setpoint_timeout_ms = \"50 ms\"",
    );
    put(
        "unit-in-value",
        t.clone(),
        PathBuf::new(),
        line_of(&t, "setpoint_timeout_ms"),
        "setpoint_timeout_ms",
        true,
    );
    let t = edit(CONFIG, "k_p =", "k_p = -0.01");
    put(
        "negative-gain",
        t.clone(),
        PathBuf::new(),
        line_of(&t, "k_p ="),
        "controller.k_p",
        true,
    );
    let t = edit(CONFIG, "gradient =", "gradient = \"central\"");
    put(
        "unknown-gradient",
        t.clone(),
        PathBuf::new(),
        line_of(&t, "gradient ="),
        "controller.gradient",
        true,
    );
    let t = edit(
        CONFIG,
        "pose_mm_deg =",
        "pose_mm_deg = [-50.0, 40.0, 1500.0, 45.0, 0.0]",
    );
    put(
        "unreachable-initial-pose",
        t.clone(),
        PathBuf::new(),
        line_of(&t, "pose_mm_deg"),
        "initial.pose_mm_deg",
        true,
    );
    let t = edit(CONFIG, "stream_delay_ms =", "stream_delay_ms = 500");
    put(
        "stream-delay-too-long",
        t.clone(),
        PathBuf::new(),
        line_of(&t, "stream_delay_ms"),
        "motion.stream_delay_ms",
        true,
    );
    // The arm config (issue 12): its start is `joints_deg`, a hexapod's is the pose.
    let t = edit(ARM_CONFIG, "joints_deg =", "# no start joints");
    put(
        "arm-without-start-joints",
        t.clone(),
        PathBuf::new(),
        line_of(&t, "[initial]"),
        "initial.joints_deg",
        true,
    );
    let t = edit(
        ARM_CONFIG,
        "joints_deg =",
        "joints_deg = [2.86, -74.5, 108.9, -114.6, -22.9, 77.3]\npose_mm_deg = [0.0, 0.0, 500.0, 0.0, 0.0]",
    );
    put(
        "arm-with-a-pose",
        t.clone(),
        PathBuf::new(),
        line_of(&t, "pose_mm_deg"),
        "initial.pose_mm_deg",
        true,
    );
    let t = edit(
        ARM_CONFIG,
        "joints_deg =",
        "joints_deg = [2.86, -74.5, 108.9, -114.6, -22.9, 400.0]",
    );
    put(
        "arm-joint-outside-its-limits",
        t.clone(),
        PathBuf::new(),
        line_of(&t, "joints_deg"),
        "initial.joints_deg",
        true,
    );
    let t = edit(
        ARM_CONFIG,
        "joints_deg =",
        "joints_deg = [2.86, -74.5, 108.9, -114.6, 0.0, 77.3]",
    );
    put(
        "arm-singular-start",
        t.clone(),
        PathBuf::new(),
        line_of(&t, "joints_deg"),
        "initial.joints_deg",
        true,
    );
    let t = edit(
        CONFIG,
        "phi_z_deg =",
        "phi_z_deg = 45.0\njoints_deg = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
    );
    put(
        "hexapod-with-start-joints",
        t.clone(),
        PathBuf::new(),
        line_of(&t, "joints_deg"),
        "initial.joints_deg",
        true,
    );
    // Issue 25: the service starts from the robot; without a joint-state service a config
    // must say that it is an offline / simulated set-up (`source = "static"`).
    for (name, base) in [
        ("service-without-joint-state", CONFIG),
        ("arm-service-without-joint-state", ARM_CONFIG),
    ] {
        let t = edit(
            base,
            "joint_state_service =",
            "# joint_state_service removed",
        );
        put(
            name,
            t.clone(),
            PathBuf::new(),
            line_of(&t, "[initial]"),
            "initial.joint_state_service",
            true,
        );
    }
    let t = edit(CONFIG, "source =", "source = \"simulated\"");
    put(
        "unknown-initial-source",
        t.clone(),
        PathBuf::new(),
        line_of(&t, "source ="),
        "initial.source",
        true,
    );
    // Range checks (issue 25 item 7): timeouts, periods, rates, caps; a value that would
    // wrap when scaled to ns is refused, not wrapped into range.
    for (name, from, to, field) in [
        (
            "timeout-above-1s",
            "setpoint_timeout_ms =",
            "setpoint_timeout_ms = 60000",
            "loop.setpoint_timeout_ms",
        ),
        (
            "timeout-wraps",
            "setpoint_timeout_ms =",
            "setpoint_timeout_ms = 18446744073709",
            "loop.setpoint_timeout_ms",
        ),
        (
            "wakeup-budget-wraps",
            "wakeup_budget_us =",
            "wakeup_budget_us = 18446744073709552",
            "loop.wakeup_budget_us",
        ),
        (
            "period-too-short",
            "period_us =",
            "period_us = 10",
            "loop.period_us",
        ),
        (
            "catch-up-cap",
            "max_catch_up_cycles =",
            "max_catch_up_cycles = 100000",
            "loop.max_catch_up_cycles",
        ),
        (
            "stop-beyond-the-unit-timeout",
            "max_stop_cycles =",
            "max_stop_cycles = 60000",
            "loop.max_stop_cycles",
        ),
        (
            "status-rate",
            "status_rate_hz =",
            "status_rate_hz = 5000.0",
            "telemetry.status_rate_hz",
        ),
    ] {
        let t = edit(CONFIG, from, to);
        let line = line_of(&t, to.split(" =").next().unwrap());
        put(name, t, PathBuf::new(), line, field, true);
    }
    let t = edit(
        CONFIG,
        "max_planning_time_ms =",
        "max_planning_time_ms = 60001",
    );
    let line = line_of(&t, "max_planning_time_ms");
    put(
        "planning-bound",
        t,
        PathBuf::new(),
        line,
        "jobs.max_planning_time_ms",
        true,
    );
    let robot = edit(ROBOT, "platform_radius_m =", "platform_radius_m = -0.15");
    let rp = d.0.join("robots/bad_geometry.toml");
    std::fs::write(&rp, &robot).unwrap();
    let t = edit(CONFIG, "file =", "file = \"robots/bad_geometry.toml\"");
    put(
        "bad-geometry",
        t,
        rp,
        line_of(&robot, "platform_radius_m"),
        "geometry.platform_radius_m",
        true,
    );
    v.into_iter().map(|(_, c)| c).collect()
}

#[test]
fn invalid_configs_are_refused_with_file_line_and_field() {
    let d = Dir::new("invalid");
    let mut gaps = Vec::new();
    for c in cases(&d) {
        let cfg = d.0.join(format!("{}.toml", c.name));
        for args in [&["check", "--config"][..], &["run", "--config"][..]] {
            let (code, err) = run(args, &cfg);
            println!("{} / {}: exit {code:?}: {}", c.name, args[0], err.trim());
            assert!(code.is_some_and(|c| c != 0), "{}: exit {code:?}", c.name);
            assert_eq!(code, Some(2), "{}", c.name);
            let loc = format!("{}:{}:", c.file.display(), c.line);
            assert!(err.contains(&loc), "{}: '{loc}' not in: {err}", c.name);
            if err.contains(c.field) {
                continue;
            }
            assert!(
                !c.field_required,
                "{}: field '{}' not named: {err}",
                c.name, c.field
            );
            gaps.push(format!("{} ({}): {}", c.name, args[0], err.trim()));
        }
    }
    assert!(gaps.is_empty(), "fields not named: {gaps:?}");
}

#[test]
fn the_shipped_arm_config_passes_check() {
    let d = Dir::new("shipped-arm");
    let p = d.0.join("motiongen_ur5.toml");
    std::fs::write(&p, ARM_CONFIG).unwrap();
    let out = Command::new(BIN)
        .args(["check", "--config"])
        .arg(&p)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text} {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("robot 'ur5_spindle'"), "{text}");
}

#[test]
fn the_shipped_config_passes_check() {
    let d = Dir::new("shipped");
    let p = d.0.join("motiongen.toml");
    std::fs::write(&p, CONFIG).unwrap();
    let out = Command::new(BIN)
        .args(["check", "--config"])
        .arg(&p)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
