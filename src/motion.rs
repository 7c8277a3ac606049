//! The motion layer the loop drives: setpoint semantics (track, target, hold, stop), controlled
//! stops, jump rejection and the output safety gate around the hexapod
//! [`NullspaceController`]. Implements [`CycleController`].
//!
//! Rules (DESIGN.md §6): after construction nothing here allocates, locks, logs or does I/O;
//! every step is bounded. Every command it writes is finite, inside the q, q̇ and q̈ limits and
//! on the constraint manifold: a controller step whose output fails that gate is discarded
//! (the controller state is restored from a copy) and the task is brought to a controlled stop
//! from the last safe state instead.
//!
//! Semantics:
//! - `track`: the setpoint's (y, ẏ, ÿ) is the task of this sample. It must continue the
//!   commanded task: |y − y_pred| ≤ `jump_tolerance` (y_pred = the last task state advanced by
//!   one sample), |ẏ| ≤ v_max, |ÿ| ≤ a_max; otherwise it is rejected (counted in the status
//!   code) and a controlled stop follows.
//! - `target`: y is a goal pose; a jerk-limited rest-to-rest approach with the configured task
//!   limits is generated here ([`OnlineSCurve`]). From motion the task first stops.
//! - `hold`: the task decelerates to rest and stays; the nullspace optimisation goes on.
//! - `stop`: task and nullspace motion decelerate to rest and stay.
//! - No new setpoint in a period: `track` extrapolates with constant acceleration; the loop
//!   calls [`CycleController::controlled_stop`] once the stream is stale.

use motiongen_control::nullspace::{
    flags, ControllerParams, JointCommand as CtrlCommand, NullspaceController, StepStatus,
    TaskSetpoint as CtrlSetpoint,
};
use motiongen_control::trajectory::{OnlineSCurve, SCurveParams};
use motiongen_daemon::{CycleController, CycleInfo, StatusCode, StopStatus};
use motiongen_ipc::messages::{ActiveLimits, JointCommand, SetpointMode, TaskSetpoint};
use motiongen_kinematics::hexapod::{HexapodModel, JointLimitArrays, Vector36, NQ};
use nalgebra::{SVector, Vector5, Vector6};

/// Status codes the motion layer reports in [`JointCommand::status`] (0 = ok). 1..=4 are the
/// controller's [`motiongen_control::nullspace::StepError`] codes for a rejected setpoint.
pub mod codes {
    /// Everything nominal.
    pub const OK: u32 = 0;
    /// Setpoint rejected: not finite (the loop rejects these first).
    pub const REJECT_NON_FINITE: u32 = 1;
    /// Setpoint rejected: φy within the gimbal-lock margin.
    pub const REJECT_GIMBAL_LOCK: u32 = 2;
    /// Setpoint rejected: the kinematics fail there.
    pub const REJECT_KINEMATICS: u32 = 3;
    /// Setpoint rejected: a joint position limit cannot be met there.
    pub const REJECT_WORKSPACE: u32 = 4;
    /// Setpoint rejected: it jumps (position, velocity or acceleration beyond the task limits).
    pub const REJECT_JUMP: u32 = 10;
    /// The controller's output failed the safety gate (a limit would be exceeded): discarded,
    /// controlled stop.
    pub const REJECT_UNSAFE: u32 = 11;
    /// Controlled stop in progress (task decelerating).
    pub const STOPPING: u32 = 20;
    /// Holding at rest.
    pub const HOLDING: u32 = 21;
    /// Near a type-II singularity: outputs finite and limited, quality degraded.
    pub const DEGRADED_SINGULAR: u32 = 30;
}

/// Validated parameters of the motion layer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionParams {
    /// Nullspace controller parameters (dt must equal the loop period).
    pub controller: ControllerParams,
    /// Task velocity limits (m/s for r, rad/s for φx, φy).
    pub task_v_max: Vector5<f64>,
    /// Task acceleration limits (m/s², rad/s²); also the deceleration of controlled stops.
    pub task_a_max: Vector5<f64>,
    /// Jerk time of generated targets, s.
    pub task_t_jerk_s: f64,
    /// Allowed |y − y_pred| of a tracked setpoint (m for r, rad for angles).
    pub jump_tolerance: Vector5<f64>,
    /// Setpoints with |φy| > 90° − margin are rejected, rad.
    pub gimbal_margin_rad: f64,
    /// Start pose of the platform (y, φz) when no joint state is measured.
    pub initial_x: Vector6<f64>,
}

/// What the task is doing.
#[derive(Clone, Copy, Debug, PartialEq)]
enum TaskMode {
    /// At rest, nullspace optimisation active.
    Holding,
    /// Following the stream.
    Tracking,
    /// Following the generated approach to a target.
    Target,
    /// Decelerating; then `then`.
    Stopping { then_stop_nullspace: bool },
    /// At rest, nullspace motion stopped too.
    Stopped,
}

/// The hexapod motion layer: owns the controller, the task state and every buffer.
pub struct MotionController {
    ctrl: NullspaceController,
    backup: NullspaceController,
    limits: JointLimitArrays<NQ>,
    p: MotionParams,
    y: Vector5<f64>,
    yd: Vector5<f64>,
    ydd: Vector5<f64>,
    mode: TaskMode,
    gen: OnlineSCurve<5>,
    pending_target: Option<Vector5<f64>>,
    out: CtrlCommand,
    status: Option<StepStatus>,
    last_code: u32,
    /// Counters of rejections by code (read from outside through [`Self::rejections`]).
    rejections: [u64; 16],
}

/// A task state (y, ẏ, ÿ).
type TaskState = (Vector5<f64>, Vector5<f64>, Vector5<f64>);

fn y_of(x: &Vector6<f64>) -> Vector5<f64> {
    Vector5::new(x[0], x[1], x[2], x[3], x[4])
}

impl MotionController {
    /// Build from a model, parameters and the start pose x0 (platform pose incl. φz).
    pub fn new(model: &HexapodModel, p: &MotionParams) -> Result<Self, String> {
        let ctrl = NullspaceController::new(model, &p.controller, p.initial_x[5])
            .map_err(|e| e.describe().to_string())?;
        let y0 = y_of(&p.initial_x);
        model
            .ik(&p.initial_x)
            .map_err(|e| format!("initial pose: {e}"))?;
        let gen_params = SCurveParams::new(
            SVector::<f64, 5>::from_fn(|i, _| p.task_v_max[i]),
            (p.task_v_max.component_div(&p.task_a_max)).max(),
            p.task_t_jerk_s,
            p.controller.dt_s,
        )
        .map_err(|e| format!("task limits: {e:?}"))?;
        let gen = OnlineSCurve::new(y0, &gen_params).map_err(|e| format!("task limits: {e:?}"))?;
        let mut me = Self {
            backup: ctrl.clone(),
            ctrl,
            limits: model.joint_limits(),
            p: *p,
            y: y0,
            yd: Vector5::zeros(),
            ydd: Vector5::zeros(),
            mode: TaskMode::Holding,
            gen,
            pending_target: None,
            out: CtrlCommand::default(),
            status: None,
            last_code: codes::OK,
            rejections: [0; 16],
        };
        // The initial pose must be commandable.
        let sp = CtrlSetpoint::at_rest(y0);
        let mut out = CtrlCommand::default();
        let mut probe = me.ctrl.clone();
        probe
            .hold_step(&sp, &mut out)
            .map_err(|e| format!("initial pose: {}", e.describe()))?;
        if !me.safe(&out) {
            return Err("initial pose violates a joint limit".into());
        }
        me.out = out;
        Ok(me)
    }

    /// Start from measured actuator positions θ (hexapod forward kinematics from the
    /// configured initial pose as the guess). Cold path.
    pub fn start_from_theta(
        &mut self,
        model: &HexapodModel,
        theta_m: &Vector6<f64>,
    ) -> Result<(), String> {
        let (x, _) = model
            .forward(theta_m, &self.p.initial_x, 100, 1e-12)
            .map_err(|e| format!("forward kinematics from measured actuators: {e}"))?;
        self.y = y_of(&x);
        self.ctrl.reset(x[5], 0.0);
        Ok(())
    }

    /// Rejections counted per status code (index = code, codes ≥ 16 in the last slot).
    pub fn rejections(&self) -> &[u64; 16] {
        &self.rejections
    }

    /// The last controller status.
    pub fn last_status(&self) -> Option<&StepStatus> {
        self.status.as_ref()
    }

    /// The current task pose y.
    pub fn task_y(&self) -> Vector5<f64> {
        self.y
    }

    /// The current φz, rad.
    pub fn phi_z_rad(&self) -> f64 {
        self.ctrl.phi_z_rad()
    }

    fn reject(&mut self, code: u32) {
        self.rejections[(code as usize).min(15)] += 1;
        self.last_code = code;
    }

    /// Safety gate: finite, inside every limit (with 1e-9 relative slack).
    fn safe(&self, c: &CtrlCommand) -> bool {
        let l = &self.limits;
        for i in 0..NQ {
            let ok = c.q[i].is_finite()
                && c.qd[i].is_finite()
                && c.qdd[i].is_finite()
                && c.q[i] >= l.q_min[i]
                && c.q[i] <= l.q_max[i]
                && c.qd[i].abs() <= l.qd_max[i] * (1.0 + 1e-9)
                && c.qdd[i].abs() <= l.qdd_max[i] * (1.0 + 1e-9);
            if !ok {
                return false;
            }
        }
        c.x.iter().all(|v| v.is_finite())
    }

    /// Advance the task state by one sample with constant acceleration.
    fn advance_task(&mut self) {
        let dt = self.p.controller.dt_s;
        self.y += self.yd * dt + self.ydd * (0.5 * dt * dt);
        self.yd += self.ydd * dt;
    }

    /// One sample of task deceleration to rest (per axis, within task_a_max, no overshoot).
    fn decelerate_task(&mut self) {
        let dt = self.p.controller.dt_s;
        for i in 0..5 {
            let a = self.p.task_a_max[i];
            let v = self.yd[i];
            let dv = (-v).clamp(-a * dt, a * dt);
            self.ydd[i] = dv / dt;
        }
    }

    fn at_rest_task(&self) -> bool {
        self.yd.iter().all(|v| *v == 0.0) && self.ydd.iter().all(|v| *v == 0.0)
    }

    /// Run one controller step for the current task state (y, ẏ, ÿ). Restores the controller
    /// and returns false if the step failed or its output is unsafe.
    fn control(&mut self, nullspace: bool) -> Result<(), u32> {
        let sp = CtrlSetpoint {
            y: self.y,
            yd: self.yd,
            ydd: self.ydd,
        };
        self.backup.clone_from(&self.ctrl);
        let mut out = CtrlCommand::default();
        let r = if nullspace {
            self.ctrl.step(&sp, &mut out)
        } else {
            self.ctrl.hold_step(&sp, &mut out)
        };
        match r {
            Ok(st) if self.safe(&out) => {
                self.out = out;
                self.status = Some(st);
                Ok(())
            }
            Ok(_) => {
                self.ctrl.clone_from(&self.backup);
                Err(codes::REJECT_UNSAFE)
            }
            Err(e) => {
                self.ctrl.clone_from(&self.backup);
                Err(e.code() as u32)
            }
        }
    }

    /// Fallback when even the stop step fails the gate: repeat the last safe pose at rest.
    /// (The last command was safe; holding it with zero rates is inside every limit.)
    fn freeze(&mut self) {
        self.out.qd = Vector36::zeros();
        self.out.qdd = Vector36::zeros();
        self.out.xd = Vector6::zeros();
        self.out.xdd = Vector6::zeros();
        self.yd = Vector5::zeros();
        self.ydd = Vector5::zeros();
        let x = self.out.x;
        self.y = y_of(&x);
        self.ctrl.reset(x[5], 0.0);
    }

    /// A stop cycle: task decelerates, nullspace stops (or keeps optimising when holding).
    fn stop_cycle(&mut self, stop_nullspace: bool) -> bool {
        self.decelerate_task();
        let saved = (self.y, self.yd, self.ydd);
        match self.control(!stop_nullspace) {
            Ok(()) => {}
            Err(_) => {
                // Retry without nullspace motion, then freeze.
                (self.y, self.yd, self.ydd) = saved;
                if self.control(false).is_err() {
                    self.freeze();
                    return true;
                }
            }
        }
        self.advance_task();
        if self.yd.norm() < 1e-12 {
            self.yd = Vector5::zeros();
        }
        let rest_ns = !stop_nullspace || self.ctrl.phi_z_rate_rad_s().abs() < 1e-9;
        if self.yd == Vector5::zeros() {
            self.ydd = Vector5::zeros();
        }
        self.at_rest_task() && (rest_ns || !stop_nullspace)
    }

    fn start_target(&mut self, goal: Vector5<f64>) {
        let mut params = *self.gen.params();
        let _ = &mut params;
        if let Ok(g) = OnlineSCurve::new(self.y, &params) {
            self.gen = g;
            if self.gen.set_target(goal).is_ok() {
                self.mode = TaskMode::Target;
            }
        }
    }

    fn check_track(&self, sp: &TaskSetpoint) -> Result<TaskState, u32> {
        let y = Vector5::from_column_slice(&sp.y);
        let yd = Vector5::from_column_slice(&sp.yd);
        let ydd = Vector5::from_column_slice(&sp.ydd);
        if !(y.iter().chain(yd.iter()).chain(ydd.iter())).all(|v| v.is_finite()) {
            return Err(codes::REJECT_NON_FINITE);
        }
        if y[4].abs() > core::f64::consts::FRAC_PI_2 - self.p.gimbal_margin_rad {
            return Err(codes::REJECT_GIMBAL_LOCK);
        }
        let dt = self.p.controller.dt_s;
        let y_pred = self.y + self.yd * dt + self.ydd * (0.5 * dt * dt);
        for i in 0..5 {
            if (y[i] - y_pred[i]).abs() > self.p.jump_tolerance[i]
                || yd[i].abs() > self.p.task_v_max[i] * (1.0 + 1e-9)
                || ydd[i].abs() > self.p.task_a_max[i] * (1.0 + 1e-9)
            {
                return Err(codes::REJECT_JUMP);
            }
        }
        Ok((y, yd, ydd))
    }

    fn track(&mut self, sp: &TaskSetpoint) -> u32 {
        match self.check_track(sp) {
            Ok((y, yd, ydd)) => {
                let saved = (self.y, self.yd, self.ydd);
                (self.y, self.yd, self.ydd) = (y, yd, ydd);
                match self.control(true) {
                    Ok(()) => {
                        self.mode = TaskMode::Tracking;
                        codes::OK
                    }
                    Err(code) => {
                        (self.y, self.yd, self.ydd) = saved;
                        self.reject(code);
                        self.mode = TaskMode::Stopping {
                            then_stop_nullspace: false,
                        };
                        self.stop_cycle(false);
                        code
                    }
                }
            }
            Err(code) => {
                self.reject(code);
                self.mode = TaskMode::Stopping {
                    then_stop_nullspace: false,
                };
                self.stop_cycle(false);
                code
            }
        }
    }

    fn continue_mode(&mut self) -> u32 {
        match self.mode {
            TaskMode::Tracking => {
                // No new setpoint this period: extrapolate the stream.
                self.advance_task();
                match self.control(true) {
                    Ok(()) => codes::OK,
                    Err(code) => {
                        self.reject(code);
                        self.mode = TaskMode::Stopping {
                            then_stop_nullspace: false,
                        };
                        code
                    }
                }
            }
            TaskMode::Target => {
                let (p, v, a) = self.gen.step(self.p.controller.dt_s);
                let (sy, syd, sydd) = (self.y, self.yd, self.ydd);
                (self.y, self.yd, self.ydd) = (p, v, a);
                match self.control(true) {
                    Ok(()) => {
                        if self.gen.target().is_none()
                            || self.at_rest_task() && self.gen.state().0 == self.y
                        {
                            // Arrived (the generator is at rest at its target).
                        }
                        codes::OK
                    }
                    Err(code) => {
                        (self.y, self.yd, self.ydd) = (sy, syd, sydd);
                        self.reject(code);
                        self.mode = TaskMode::Stopping {
                            then_stop_nullspace: false,
                        };
                        code
                    }
                }
            }
            TaskMode::Holding => {
                if self.control(true).is_err() && self.control(false).is_err() {
                    self.freeze();
                }
                codes::HOLDING
            }
            TaskMode::Stopped => {
                if self.control(false).is_err() {
                    self.freeze();
                }
                codes::HOLDING
            }
            TaskMode::Stopping {
                then_stop_nullspace,
            } => {
                if self.stop_cycle(then_stop_nullspace) {
                    self.mode = if then_stop_nullspace {
                        TaskMode::Stopped
                    } else {
                        TaskMode::Holding
                    };
                    if let Some(goal) = self.pending_target.take() {
                        self.start_target(goal);
                    }
                }
                codes::STOPPING
            }
        }
    }

    fn write(&self, cmd: &mut JointCommand, code: u32) {
        let o = &self.out;
        cmd.n_joints = NQ as u32;
        cmd.n_actuated = 6;
        for i in 0..NQ {
            cmd.q[i] = o.q[i];
            cmd.qd[i] = o.qd[i];
            cmd.qdd[i] = o.qdd[i];
        }
        for i in 0..6 {
            cmd.theta[i] = o.q[6 * i + 2];
            cmd.thetad[i] = o.qd[6 * i + 2];
            cmd.thetadd[i] = o.qdd[6 * i + 2];
            cmd.x[i] = o.x[i];
        }
        let (h, f) = self
            .status
            .map(|s| (s.h, s.active_limits))
            .unwrap_or((f64::NAN, 0));
        cmd.h = if h.is_finite() { h } else { f64::MAX };
        let mut al = 0;
        if f & flags::ACC_LIMIT != 0 {
            al |= ActiveLimits::ACCELERATION;
        }
        if f & flags::VEL_LIMIT != 0 {
            al |= ActiveLimits::VELOCITY;
        }
        if f & flags::POS_LIMIT != 0 {
            al |= ActiveLimits::POSITION;
        }
        if f & flags::TASK_INFEASIBLE != 0 {
            al |= ActiveLimits::TASK_CLIPPED;
        }
        cmd.active_limits = al;
        cmd.status = if code == codes::OK && f & flags::NEAR_SINGULAR != 0 {
            codes::DEGRADED_SINGULAR
        } else {
            code
        };
    }
}

impl CycleController for MotionController {
    fn warm_up(&mut self) {
        // Touch every path once on copies so the loop's first cycles are not cold.
        let mut probe = self.ctrl.clone();
        let sp = CtrlSetpoint::at_rest(self.y);
        let mut out = CtrlCommand::default();
        for _ in 0..10 {
            let _ = probe.step(&sp, &mut out);
            let _ = probe.hold_step(&sp, &mut out);
        }
    }

    fn step(
        &mut self,
        setpoint: Option<&TaskSetpoint>,
        _info: &CycleInfo,
        cmd: &mut JointCommand,
    ) -> StatusCode {
        let code = match setpoint {
            Some(sp) => match SetpointMode::from_u32(sp.mode) {
                Some(SetpointMode::Track) => match self.mode {
                    TaskMode::Stopping { .. } if !self.at_rest_task() => {
                        // A stop in progress finishes before the stream may take over again.
                        self.continue_mode()
                    }
                    _ => self.track(sp),
                },
                Some(SetpointMode::Target) => {
                    let goal = Vector5::from_column_slice(&sp.y);
                    if goal[4].abs() > core::f64::consts::FRAC_PI_2 - self.p.gimbal_margin_rad {
                        self.reject(codes::REJECT_GIMBAL_LOCK);
                        self.continue_mode()
                    } else if self.at_rest_task() {
                        self.start_target(goal);
                        self.continue_mode()
                    } else if self.mode == TaskMode::Target {
                        // Retarget while moving: the generator brakes, then goes.
                        let _ = self.gen.set_target(goal);
                        self.continue_mode()
                    } else {
                        self.pending_target = Some(goal);
                        self.mode = TaskMode::Stopping {
                            then_stop_nullspace: false,
                        };
                        self.continue_mode()
                    }
                }
                Some(SetpointMode::Hold) => {
                    if !matches!(self.mode, TaskMode::Holding | TaskMode::Stopping { .. }) {
                        self.mode = TaskMode::Stopping {
                            then_stop_nullspace: false,
                        };
                    }
                    self.continue_mode()
                }
                Some(SetpointMode::Stop) | None => {
                    if self.mode != TaskMode::Stopped {
                        self.mode = TaskMode::Stopping {
                            then_stop_nullspace: true,
                        };
                    }
                    self.continue_mode()
                }
            },
            None => self.continue_mode(),
        };
        self.write(cmd, code);
        code
    }

    fn controlled_stop(&mut self, _info: &CycleInfo, cmd: &mut JointCommand) -> StopStatus {
        if !matches!(self.mode, TaskMode::Stopped) {
            self.mode = TaskMode::Stopping {
                then_stop_nullspace: true,
            };
        }
        let code = self.continue_mode();
        let at_rest = self.mode == TaskMode::Stopped;
        self.write(cmd, code);
        StopStatus { at_rest, code }
    }
}
