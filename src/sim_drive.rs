//! The simulated drive: six actuators that follow the daemon's commands and stop by themselves
//! when the commands stop or come from another daemon instance — the drive side's contract of
//! `docs/ABI.md` ("Drive side"; numbers in `motiongen_ipc::drive`), as a CiA 402 drive's quick
//! stop does it.
//!
//! [`SimDrive`] is the state machine alone (no I/O, no clock: times are passed in), so the
//! tests can drive it sample by sample; [`run`] puts it on iceoryx2: it publishes
//! `ActuatorState` on the joint-state service every period from the simulated positions,
//! subscribes to `{prefix}/command`, checks every command with the project's command checker
//! ([`crate::cli_daemon::Checker`]) and tells instances apart by the sample header's publisher
//! id. `motiongen sim-drive` (`src/cli_drive.rs`) and `motiongen demo` use it.
//!
//! Model: the drive's state advances one sample per command it follows (ideal following, or a
//! first-order lag per actuator, exact discretisation) and one sample per own period while it
//! stops or holds; `ActuatorState.sequence` is that sample index, so consecutive sequences are
//! one period of motion apart. What it may not do: be used by the service (it is a
//! simulation), or move an actuator by more than its q̇/q̈ limits allow between two samples of
//! its own (its quick stop is a constant deceleration within `qdd_max`, synchronised).

use crate::app_config::{AppConfig, DaemonModel};
use crate::cli_daemon::{CheckedRobot, Checker, StreamReport};
use motiongen_daemon::clock::{monotonic_ns, sleep_until_ns};
use motiongen_ipc::drive::{COMMAND_TIMEOUT_PERIODS, QUICK_STOP_DECEL_FRACTION};
use motiongen_ipc::{ActuatorState, JointCommand, ServiceKind, ServiceNames};
use serde_json::json;

/// Position, velocity and acceleration limits of the six actuators (SI).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriveLimits {
    /// Lower position limit, m or rad.
    pub q_min: [f64; 6],
    /// Upper position limit, m or rad.
    pub q_max: [f64; 6],
    /// Velocity limit, m/s or rad/s.
    pub qd_max: [f64; 6],
    /// Acceleration limit, m/s² or rad/s².
    pub qdd_max: [f64; 6],
}

impl DriveLimits {
    /// The actuators of a config's robot: a hexapod's six legs (the strokes), an arm's joints.
    pub fn of(cfg: &AppConfig) -> Self {
        use motiongen_kinematics::pointing::PointingModel;
        let (l, idx): (
            motiongen_kinematics::pointing::JointLimitArrays<36>,
            [usize; 6],
        ) = match &cfg.model {
            DaemonModel::Hexapod(m) => (m.joint_limits(), core::array::from_fn(|i| 6 * i + 2)),
            DaemonModel::Arm { model, .. } => {
                let a = model.limits_of();
                let mut l = motiongen_kinematics::pointing::JointLimitArrays {
                    q_min: [0.0; 36],
                    q_max: [0.0; 36],
                    qd_max: [0.0; 36],
                    qdd_max: [0.0; 36],
                };
                l.q_min[..6].copy_from_slice(&a.q_min);
                l.q_max[..6].copy_from_slice(&a.q_max);
                l.qd_max[..6].copy_from_slice(&a.qd_max);
                l.qdd_max[..6].copy_from_slice(&a.qdd_max);
                (l, core::array::from_fn(|i| i))
            }
        };
        Self {
            q_min: idx.map(|k| l.q_min[k]),
            q_max: idx.map(|k| l.q_max[k]),
            qd_max: idx.map(|k| l.qd_max[k]),
            qdd_max: idx.map(|k| l.qdd_max[k]),
        }
    }
}

/// How an actuator follows its command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Follow {
    /// Position and velocity equal the command's.
    Ideal,
    /// First-order lag with time constant `tau_s` (s): θ_k = θ_cmd + (θ_{k−1} − θ_cmd)·e^(−T/τ).
    FirstOrder {
        /// Time constant, s (> 0).
        tau_s: f64,
    },
}

/// The drive's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriveOptions {
    /// Sample time T (the daemon's loop period), s.
    pub dt_s: f64,
    /// How the actuators follow.
    pub follow: Follow,
    /// Quick stop after this long without a new command, ns.
    pub timeout_ns: u64,
    /// Quick-stop deceleration as a fraction of `qdd_max` (0 < f ≤ 1).
    pub quick_stop_fraction: f64,
}

impl DriveOptions {
    /// The contract's defaults (`motiongen_ipc::drive`) at period `dt_s`, ideal following.
    pub fn contract(dt_s: f64) -> Self {
        Self {
            dt_s,
            follow: Follow::Ideal,
            timeout_ns: (COMMAND_TIMEOUT_PERIODS as f64 * dt_s * 1e9).round() as u64,
            quick_stop_fraction: QUICK_STOP_DECEL_FRACTION,
        }
    }
}

/// What the drive is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DrivePhase {
    /// At rest, holding; accepts an instance whose first command continues the state.
    Holding,
    /// Following one daemon instance.
    Following,
    /// Decelerating to rest by itself.
    QuickStop,
}

/// Why a quick stop began.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopCause {
    /// No new command within the timeout.
    Timeout,
    /// A command from another daemon instance (publisher id or sequence).
    ForeignInstance,
    /// A command that failed the checker.
    InvalidCommand,
}

/// What the drive counted.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DriveReport {
    /// Commands received.
    pub commands: u64,
    /// Commands followed.
    pub followed: u64,
    /// Commands that failed the checker (finite, limits, manifold, consecutive steps) or, as an
    /// instance's first, did not continue the drive's state.
    pub violations: u64,
    /// Commands not followed (another instance, during a stop, not continuing the state).
    pub refused: u64,
    /// Daemon instances followed (each from rest, continuing the state).
    pub instances: u64,
    /// Quick stops, and by cause.
    pub quick_stops: u64,
    /// … because commands stopped.
    pub stops_timeout: u64,
    /// … because another instance sent.
    pub stops_foreign: u64,
    /// … because a command failed the checks.
    pub stops_invalid: u64,
    /// Commands missing inside an instance's sequence.
    pub sequence_gaps: u64,
    /// Longest time between two commands followed of one instance, ms.
    pub max_gap_ms: f64,
    /// Largest quick-stop deceleration / `qdd_max` over all actuators and stops.
    pub max_stop_decel_ratio: f64,
    /// Quick-stop samples outside the position limits.
    pub stop_beyond_limits: u64,
    /// Motion samples (the `ActuatorState.sequence` of the last one).
    pub samples: u64,
}

impl DriveReport {
    /// The report as one JSON object.
    pub fn json(&self) -> serde_json::Value {
        json!({
            "commands": self.commands, "followed": self.followed, "violations": self.violations,
            "refused": self.refused, "instances": self.instances,
            "quick_stops": self.quick_stops,
            "quick_stops_by_cause": {"timeout": self.stops_timeout, "foreign_instance": self.stops_foreign, "invalid_command": self.stops_invalid},
            "sequence_gaps": self.sequence_gaps, "max_gap_ms": self.max_gap_ms,
            "max_stop_decel_ratio": self.max_stop_decel_ratio,
            "stop_beyond_limits": self.stop_beyond_limits, "samples": self.samples,
        })
    }

    /// One line for people.
    pub fn line(&self) -> String {
        format!(
            "sim-drive: {} commands ({} followed, {} refused) from {} daemon instance(s); {} violations; {} quick stops (timeout {}, another instance {}, invalid command {}), max deceleration {:.3} of qdd_max, {} stop samples beyond a position limit; {} sequence gaps, max gap {:.1} ms; {} samples",
            self.commands,
            self.followed,
            self.refused,
            self.instances,
            self.violations,
            self.quick_stops,
            self.stops_timeout,
            self.stops_foreign,
            self.stops_invalid,
            self.max_stop_decel_ratio,
            self.stop_beyond_limits,
            self.sequence_gaps,
            self.max_gap_ms,
            self.samples
        )
    }
}

/// The simulated drive (state machine; see the module docs).
pub struct SimDrive {
    lim: DriveLimits,
    opts: DriveOptions,
    phase: DrivePhase,
    p: [f64; 6],
    v: [f64; 6],
    decel: [f64; 6],
    stop_left: u64,
    /// (publisher id, last sequence) of the instance followed.
    instance: Option<(u128, u64)>,
    last_cmd_ns: u64,
    report: DriveReport,
}

impl SimDrive {
    /// A drive at rest at `theta0` (m or rad), holding.
    pub fn new(lim: DriveLimits, opts: DriveOptions, theta0: [f64; 6]) -> Self {
        Self {
            lim,
            opts,
            phase: DrivePhase::Holding,
            p: theta0,
            v: [0.0; 6],
            decel: [0.0; 6],
            stop_left: 0,
            instance: None,
            last_cmd_ns: 0,
            report: DriveReport::default(),
        }
    }

    /// Measured positions (m or rad).
    pub fn theta(&self) -> [f64; 6] {
        self.p
    }

    /// Velocities (m/s or rad/s).
    pub fn thetad(&self) -> [f64; 6] {
        self.v
    }

    /// What the drive does.
    pub fn phase(&self) -> DrivePhase {
        self.phase
    }

    /// The counters.
    pub fn report(&self) -> &DriveReport {
        &self.report
    }

    /// Whether a command of `publisher` with `sequence` belongs to the instance followed.
    pub fn is_followed(&self, publisher: u128, sequence: u64) -> bool {
        self.instance
            .is_some_and(|(p, s)| p == publisher && sequence > s)
    }

    /// `(θ, θ̇)` continues the drive's state by one sample within the q̈ limits.
    fn continues(&self, theta: &[f64; 6], thetad: &[f64; 6]) -> bool {
        let (dt, tol) = (self.opts.dt_s, 1.0 + 1e-9);
        (0..6).all(|i| {
            let a = self.lim.qdd_max[i];
            (theta[i] - self.p[i] - self.v[i] * dt).abs() <= 0.5 * a * dt * dt * tol + 1e-12
                && (thetad[i] - self.v[i]).abs() <= a * dt * tol + 1e-12
        })
    }

    fn apply(&mut self, theta: &[f64; 6], thetad: &[f64; 6]) {
        match self.opts.follow {
            Follow::Ideal => {
                self.p = *theta;
                self.v = *thetad;
            }
            Follow::FirstOrder { tau_s } => {
                let k = (-self.opts.dt_s / tau_s).exp();
                for (i, &target) in theta.iter().enumerate() {
                    let p = target + (self.p[i] - target) * k;
                    self.v[i] = (p - self.p[i]) / self.opts.dt_s;
                    self.p[i] = p;
                }
            }
        }
        self.report.samples += 1;
        self.report.followed += 1;
    }

    /// A command `c` of `publisher` received at `now_ns`; `valid`: it passed the command
    /// checker (against the previous command of its instance).
    pub fn on_command(&mut self, c: &JointCommand, publisher: u128, valid: bool, now_ns: u64) {
        self.report.commands += 1;
        let mut theta = [0.0; 6];
        let mut thetad = [0.0; 6];
        theta.copy_from_slice(&c.theta[..6]);
        thetad.copy_from_slice(&c.thetad[..6]);
        match self.phase {
            DrivePhase::QuickStop => self.report.refused += 1,
            DrivePhase::Following => {
                let Some((_, last)) = self
                    .instance
                    .filter(|_| self.is_followed(publisher, c.sequence))
                else {
                    self.report.refused += 1;
                    self.start_stop(StopCause::ForeignInstance);
                    return;
                };
                if !valid || !self.continues_loosely(&theta) {
                    self.report.violations += 1;
                    self.report.refused += 1;
                    self.start_stop(StopCause::InvalidCommand);
                    return;
                }
                self.report.sequence_gaps += c.sequence - last - 1;
                let gap_ms = now_ns.saturating_sub(self.last_cmd_ns) as f64 * 1e-6;
                self.report.max_gap_ms = self.report.max_gap_ms.max(gap_ms);
                self.instance = Some((publisher, c.sequence));
                self.last_cmd_ns = now_ns;
                self.apply(&theta, &thetad);
            }
            DrivePhase::Holding => {
                if self.instance.is_some_and(|(p, _)| p == publisher) {
                    // The instance this drive stopped for: never again.
                    self.report.refused += 1;
                } else if valid && self.continues(&theta, &thetad) {
                    self.report.instances += 1;
                    self.instance = Some((publisher, c.sequence));
                    self.phase = DrivePhase::Following;
                    self.last_cmd_ns = now_ns;
                    self.apply(&theta, &thetad);
                } else {
                    // A new instance that does not start where the drive stands (a step):
                    // remembered and refused for good.
                    self.report.violations += 1;
                    self.report.refused += 1;
                    self.instance = Some((publisher, c.sequence));
                }
            }
        }
    }

    /// A command of the followed instance stays within one sample of the q̇ limits from the
    /// drive's position (a lagging first-order drive is behind its command, by design).
    fn continues_loosely(&self, theta: &[f64; 6]) -> bool {
        match self.opts.follow {
            Follow::Ideal => {
                let dt = self.opts.dt_s;
                (0..6).all(|i| {
                    (theta[i] - self.p[i]).abs()
                        <= (self.lim.qd_max[i] * dt + 0.5 * self.lim.qdd_max[i] * dt * dt)
                            * (1.0 + 1e-9)
                            + 1e-12
                })
            }
            Follow::FirstOrder { .. } => true,
        }
    }

    /// One period of the drive's own clock at `now_ns` (after the commands received in it).
    pub fn on_cycle(&mut self, now_ns: u64) {
        match self.phase {
            DrivePhase::Following => {
                if now_ns.saturating_sub(self.last_cmd_ns) > self.opts.timeout_ns {
                    self.start_stop(StopCause::Timeout);
                    self.stop_step();
                }
            }
            DrivePhase::QuickStop => self.stop_step(),
            DrivePhase::Holding => self.report.samples += 1,
        }
    }

    fn start_stop(&mut self, cause: StopCause) {
        self.report.quick_stops += 1;
        match cause {
            StopCause::Timeout => self.report.stops_timeout += 1,
            StopCause::ForeignInstance => self.report.stops_foreign += 1,
            StopCause::InvalidCommand => self.report.stops_invalid += 1,
        }
        let dt = self.opts.dt_s;
        // Synchronised: every actuator reaches rest after the same N samples, each at a constant
        // deceleration within its share of q̈_max.
        let n = (0..6)
            .map(|i| {
                let a = self.opts.quick_stop_fraction * self.lim.qdd_max[i];
                (self.v[i].abs() / (a * dt) - 1e-9).ceil().max(0.0) as u64
            })
            .max()
            .unwrap_or(0);
        self.stop_left = n;
        for i in 0..6 {
            self.decel[i] = if n == 0 {
                0.0
            } else {
                -self.v[i] / (n as f64 * dt)
            };
            let r = self.decel[i].abs() / self.lim.qdd_max[i];
            self.report.max_stop_decel_ratio = self.report.max_stop_decel_ratio.max(r);
        }
        self.phase = DrivePhase::QuickStop;
    }

    fn stop_step(&mut self) {
        let dt = self.opts.dt_s;
        if self.stop_left == 0 {
            self.v = [0.0; 6];
            self.phase = DrivePhase::Holding;
            self.report.samples += 1;
            return;
        }
        for i in 0..6 {
            let a = self.decel[i];
            self.p[i] += self.v[i] * dt + 0.5 * a * dt * dt;
            self.v[i] += a * dt;
            if self.p[i] < self.lim.q_min[i] || self.p[i] > self.lim.q_max[i] {
                self.report.stop_beyond_limits += 1;
            }
        }
        self.stop_left -= 1;
        if self.stop_left == 0 {
            // Exactly at rest (the constant deceleration's last sample, without round-off).
            self.v = [0.0; 6];
            self.phase = DrivePhase::Holding;
        }
        self.report.samples += 1;
    }
}

/// The simulated actuators' start: the config's static pose (a hexapod's
/// `pose_mm_deg`/`phi_z_deg` by IK, or `measured_theta_mm`; an arm's `joints_deg`).
pub fn initial_theta(cfg: &AppConfig) -> Result<[f64; 6], String> {
    Ok(match &cfg.model {
        DaemonModel::Hexapod(m) => match cfg.measured_theta_m {
            Some(t) => t.into(),
            None => m
                .ik(&cfg.motion.initial_x)
                .map_err(|e| format!("the configured pose: {e}"))?
                .theta_m()
                .into(),
        },
        DaemonModel::Arm { q0_rad, .. } => (*q0_rad).into(),
    })
}

/// The joint-state service the drive publishes on: the config's (`joint_state_service`, also
/// when `source = "static"` leaves it unread), else `{prefix}/actuator_state`.
pub fn joint_state_service(cfg: &AppConfig) -> String {
    cfg.joint_state
        .as_ref()
        .map(|s| s.service.clone())
        .or_else(|| cfg.unused_joint_state_service.clone())
        .unwrap_or_else(|| {
            format!(
                "{}/{}",
                cfg.daemon.service_prefix,
                motiongen_ipc::ACTUATOR_STATE_SUFFIX
            )
        })
}

/// Run the drive of `cfg` on iceoryx2 (see the module docs) from `theta0` until `stop()` says
/// so (polled every period); returns the report. `on_ready` is called once the services are
/// up and the first sample is published.
pub fn run(
    cfg: &AppConfig,
    opts: DriveOptions,
    theta0: [f64; 6],
    stop: &mut dyn FnMut() -> bool,
    on_ready: &mut dyn FnMut(),
) -> Result<DriveReport, String> {
    let names = ServiceNames::new(&cfg.daemon.service_prefix).map_err(|e| e.to_string())?;
    let node = crate::joint_state::node("motiongen-sim-drive")?;
    let js_name = joint_state_service(cfg);
    let js = crate::joint_state::open_service(&node, &js_name)
        .map_err(|e| format!("joint-state service '{js_name}': {e}"))?;
    let publisher = js
        .publisher_builder()
        .create()
        .map_err(|e| format!("joint-state service '{js_name}': cannot publish: {e:?}"))?;
    let commands: motiongen_daemon::services::Factory<JointCommand> =
        motiongen_daemon::services::open_or_create(&node, &names, ServiceKind::Command)
            .map_err(|e| e.to_string())?;
    let sub = commands
        .subscriber_builder()
        .buffer_size(motiongen_ipc::qos::COMMAND.subscriber_buffer_size)
        .create()
        .map_err(|e| format!("cannot subscribe to the commands: {e:?}"))?;
    let robot = match &cfg.model {
        DaemonModel::Hexapod(m) => CheckedRobot::Hexapod(m),
        DaemonModel::Arm { model, .. } => CheckedRobot::Arm(model),
    };
    let mut drive = SimDrive::new(DriveLimits::of(cfg), opts, theta0);
    // One checker per instance, fresh whenever another publisher or a restarted sequence shows.
    let mut checker: Option<(u128, u64, Checker, StreamReport)> = None;
    let period_ns = (opts.dt_s * 1e9).round() as u64;
    let mut next = monotonic_ns();
    let mut ready = false;
    while !stop() {
        let now = monotonic_ns();
        loop {
            match sub.receive() {
                Ok(Some(sample)) => {
                    let id = sample.header().publisher_id().value();
                    let c = *sample.payload();
                    let fresh = !checker
                        .as_ref()
                        .is_some_and(|(p, s, _, _)| *p == id && c.sequence > *s);
                    if fresh {
                        checker = Some((
                            id,
                            0,
                            Checker::new(robot, opts.dt_s),
                            StreamReport::default(),
                        ));
                    }
                    let Some((_, last, chk, rep)) = checker.as_mut() else {
                        continue;
                    };
                    let before = rep.invalid_commands + rep.limit_violations + rep.step_violations;
                    chk.check(&c, rep);
                    *last = c.sequence;
                    let after = rep.invalid_commands + rep.limit_violations + rep.step_violations;
                    let valid = after == before && c.n_actuated == 6 && rep.max_residual <= 1e-9;
                    drive.on_command(&c, id, valid, now);
                }
                Ok(None) => break,
                Err(e) => return Err(format!("receiving commands: {e:?}")),
            }
        }
        drive.on_cycle(now);
        let sample = ActuatorState::new(drive.report().samples, now, drive.theta());
        if publisher.send_copy(sample).is_err() {
            return Err(format!("joint-state service '{js_name}': send failed"));
        }
        if !ready {
            ready = true;
            on_ready();
        }
        next += period_ns;
        let now = monotonic_ns();
        if now > next + 100 * period_ns {
            // Far behind (a stalled VM): restart the clock instead of bursting.
            next = now;
        }
        sleep_until_ns(next);
    }
    Ok(drive.report().clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIM: DriveLimits = DriveLimits {
        q_min: [0.6; 6],
        q_max: [1.2; 6],
        qd_max: [2.0; 6],
        qdd_max: [20.0; 6],
    };
    const MS: u64 = 1_000_000;

    fn cmd(seq: u64, theta: [f64; 6], thetad: [f64; 6]) -> JointCommand {
        let mut c = JointCommand::EMPTY;
        c.sequence = seq;
        c.n_actuated = 6;
        c.theta[..6].copy_from_slice(&theta);
        c.thetad[..6].copy_from_slice(&thetad);
        c
    }

    /// A daemon moving every leg at 0.5 m/s (leg 3 at −0.3): followed, then silent; the drive
    /// stops by itself, every sample within q̈_max of the previous one, and holds.
    #[test]
    fn quick_stop_after_the_timeout_inside_the_limits() {
        let dt = 1e-3;
        let mut d = SimDrive::new(LIM, DriveOptions::contract(dt), [0.8; 6]);
        let mut v = [0.5f64; 6];
        v[3] = -0.3;
        let mut th = [0.8; 6];
        // The first command at rest (continuing the state), then ramp up at 10 m/s².
        let mut vel = [0.0; 6];
        let mut t = 0;
        for k in 1..=100u64 {
            for i in 0..6 {
                let a = (v[i] - vel[i]).clamp(-10.0 * dt, 10.0 * dt) / dt;
                th[i] += vel[i] * dt + 0.5 * a * dt * dt;
                vel[i] += a * dt;
            }
            t = k * MS;
            d.on_command(&cmd(k, th, vel), 7, true, t);
            d.on_cycle(t);
        }
        assert_eq!(d.phase(), DrivePhase::Following);
        assert_eq!(d.report().followed, 100);
        let (mut p, mut pv) = (d.theta(), d.thetad());
        let mut n = d.report().samples;
        let mut stopped_at = None;
        for k in 1..200u64 {
            d.on_cycle(t + k * MS);
            // Waiting for the timeout the drive does not advance (no new sample).
            if d.report().samples == n {
                continue;
            }
            n = d.report().samples;
            let (q, qd) = (d.theta(), d.thetad());
            for i in 0..6 {
                assert!((q[i] - p[i] - pv[i] * dt).abs() <= 0.5 * 20.0 * dt * dt * (1.0 + 1e-9));
                assert!((qd[i] - pv[i]).abs() <= 20.0 * dt * (1.0 + 1e-9));
            }
            (p, pv) = (q, qd);
            if d.phase() == DrivePhase::Holding && stopped_at.is_none() {
                stopped_at = Some(k);
            }
        }
        let k = stopped_at.expect("at rest");
        // 20 ms timeout, then 0.5 m/s at 20 m/s² = 25 samples.
        assert!((45..=47).contains(&k), "at rest after {k} ms");
        assert_eq!(d.thetad(), [0.0; 6]);
        assert_eq!((d.report().quick_stops, d.report().stops_timeout), (1, 1));
        assert!(d.report().max_stop_decel_ratio <= 1.0);
    }

    /// Another instance while following: quick stop; afterwards a new instance is followed only
    /// if its first command continues the measured state, the stopped one never again.
    #[test]
    fn another_instance_is_refused_and_a_continuing_one_accepted() {
        let dt = 1e-3;
        let mut d = SimDrive::new(LIM, DriveOptions::contract(dt), [0.8; 6]);
        d.on_command(&cmd(1, [0.8; 6], [0.0; 6]), 1, true, MS);
        assert_eq!(d.phase(), DrivePhase::Following);
        // Instance 2 (a new publisher id) while instance 1 is followed.
        d.on_command(&cmd(1, [0.8; 6], [0.0; 6]), 2, true, 2 * MS);
        assert_eq!(d.phase(), DrivePhase::QuickStop);
        assert_eq!(d.report().stops_foreign, 1);
        d.on_cycle(2 * MS);
        assert_eq!(d.phase(), DrivePhase::Holding);
        // Instance 1 again: refused (the drive stopped for it).
        d.on_command(&cmd(2, [0.8; 6], [0.0; 6]), 1, true, 3 * MS);
        assert_eq!(d.phase(), DrivePhase::Holding);
        // A new instance 3 starting 1 mm away: a step, refused for good.
        d.on_command(&cmd(1, [0.801; 6], [0.0; 6]), 3, true, 4 * MS);
        d.on_command(&cmd(2, [0.8; 6], [0.0; 6]), 3, true, 5 * MS);
        assert_eq!(d.phase(), DrivePhase::Holding);
        // Instance 4 from the measured state: followed.
        d.on_command(&cmd(1, [0.8; 6], [0.0; 6]), 4, true, 6 * MS);
        assert_eq!(d.phase(), DrivePhase::Following);
        let r = d.report();
        assert_eq!((r.instances, r.refused, r.violations), (2, 4, 1));
    }
}
