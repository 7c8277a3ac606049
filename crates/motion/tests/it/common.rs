//! Set-up shared by the tests: the daemon's default world (config/motiongen.toml values) and a
//! checker of the output invariant written from DESIGN.md §6, independent of the gate.

use motiongen_control::nullspace::ControllerParams;
use motiongen_daemon::{CycleController, CycleInfo};
use motiongen_ipc::messages::{JointCommand, SetpointMode, TaskSetpoint};
use motiongen_kinematics::ball;
use motiongen_kinematics::config::load_robot;
use motiongen_kinematics::hexapod::{HexapodModel, JointLimitArrays, Vector36, NQ};
use motiongen_kinematics::pointing::PointingModel;
use motiongen_motion::{JumpPolicy, MotionController, MotionParams};
use nalgebra::{Vector5, Vector6};

pub const DEG: f64 = std::f64::consts::PI / 180.0;
pub const DT: f64 = 1e-3;

/// The Sec. 6.2 hexapod of the daemon's default configuration.
pub fn model() -> HexapodModel {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/robots/hexapod_icinco2021_traj.toml"
    );
    *load_robot(std::path::Path::new(path))
        .expect("robot file")
        .model
        .as_hexapod()
        .expect("hexapod")
}

/// `config/motiongen.toml`'s motion parameters (set 2 gains, 100 mm/s, 20 deg/s, ...).
pub fn params() -> MotionParams {
    let (v, w, a, al) = (0.1, 20.0 * DEG, 2.0, 400.0 * DEG);
    MotionParams {
        controller: ControllerParams {
            k_p: 0.01,
            k_d: 0.002,
            k_v: 0.1,
            ..ControllerParams::default()
        },
        task_v_max: Vector5::new(v, v, v, w, w),
        task_a_max: Vector5::new(a, a, a, al, al),
        task_t_jerk_s: 0.03,
        jump_tolerance: Vector5::new(2e-4, 2e-4, 2e-4, 0.05 * DEG, 0.05 * DEG),
        gimbal_margin_rad: 5.0 * DEG,
        on_jump: JumpPolicy::Reject,
        stream_delay_samples: 0,
        initial_x: Vector6::new(-0.05, 0.04, 0.7, 45.0 * DEG, 0.0, 45.0 * DEG),
    }
}

/// y from (mm, deg).
pub fn y_mm_deg(p: [f64; 5]) -> [f64; 5] {
    [
        p[0] * 1e-3,
        p[1] * 1e-3,
        p[2] * 1e-3,
        p[3] * DEG,
        p[4] * DEG,
    ]
}

pub fn setpoint(seq: u64, mode: SetpointMode, y: [f64; 5]) -> TaskSetpoint {
    TaskSetpoint::new(seq, 0, mode, y, [0.0; 5], [0.0; 5])
}

/// Drives the controller like the loop does (one call per cycle) and checks every command.
pub struct Rig {
    pub ctl: MotionController,
    pub cmd: JointCommand,
    pub cycle: u64,
    pub check: Checker,
}

impl Rig {
    pub fn new() -> Self {
        Self::with_params(params())
    }

    /// A rig with other motion parameters.
    pub fn with_params(p: MotionParams) -> Self {
        let m = model();
        let mut ctl = MotionController::new(&m, &p).expect("controller");
        ctl.warm_up();
        Self {
            ctl,
            cmd: JointCommand::EMPTY,
            cycle: 0,
            check: Checker::new(&m),
        }
    }

    /// One controlled-stop cycle (the loop before the first setpoint / after stale).
    pub fn stop(&mut self) -> u32 {
        let info = CycleInfo {
            cycle: self.cycle,
            release_ns: self.cycle * 1_000_000,
            period_ns: 1_000_000,
        };
        let s = self.ctl.controlled_stop(&info, &mut self.cmd);
        self.cycle += 1;
        self.check.check(&self.cmd);
        s.code
    }

    /// A setpoint the loop took in this period but a newer one superseded (handed over before
    /// [`Self::step`], as the loop does).
    pub fn superseded(&mut self, sp: &TaskSetpoint) {
        self.ctl.superseded(sp);
    }

    /// One cycle with this setpoint (or none); returns the status.
    pub fn step(&mut self, sp: Option<&TaskSetpoint>) -> u32 {
        let info = CycleInfo {
            cycle: self.cycle,
            release_ns: self.cycle * 1_000_000,
            period_ns: 1_000_000,
        };
        let code = self.ctl.step(sp, &info, &mut self.cmd);
        self.cycle += 1;
        self.check.check(&self.cmd);
        code
    }
}

/// The output invariant, stated again from DESIGN.md §6 (not the gate's code): finite, inside
/// the q, q̇, q̈ limits, on the manifold, and consistent with the previous command.
pub struct Checker {
    model: HexapodModel,
    lim: JointLimitArrays<NQ>,
    prev: Option<JointCommand>,
    pub violations: u64,
    pub first: Option<String>,
    pub max_pos_ratio: f64,
    pub max_vel_ratio: f64,
}

impl Checker {
    pub fn new(model: &HexapodModel) -> Self {
        Self {
            model: *model,
            lim: model.joint_limits(),
            prev: None,
            violations: 0,
            first: None,
            max_pos_ratio: 0.0,
            max_vel_ratio: 0.0,
        }
    }

    fn bad(&mut self, what: String) {
        self.violations += 1;
        self.first.get_or_insert(what);
    }

    pub fn check(&mut self, c: &JointCommand) {
        let l = self.lim;
        let tol = 1.0 + 1e-9;
        // A ball joint (a spherical joint's three angles, from b): its |ω| and |α| are limited,
        // not its angles' rates (docs/ABI.md, "Ball joints").
        let balls = PointingModel::<NQ>::ball_joints(&self.model);
        let (wl, al) = PointingModel::<NQ>::ball_limits(&self.model);
        let in_ball = |i: usize| balls.iter().any(|&b| (b..b + 3).contains(&i));
        for i in 0..NQ {
            let rates_ok = in_ball(i)
                || (c.qd[i].abs() <= l.qd_max[i] * tol && c.qdd[i].abs() <= l.qdd_max[i] * tol);
            let ok = c.q[i].is_finite()
                && c.qd[i].is_finite()
                && c.qdd[i].is_finite()
                && c.q[i] >= l.q_min[i]
                && c.q[i] <= l.q_max[i]
                && rates_ok;
            if !ok {
                self.bad(format!("status {}: joint {i} outside a limit", c.status));
            }
        }
        for &b in balls {
            let (w, a) = (ball_omega(c, b), ball_alpha(c, b));
            if w.norm() > wl * tol || a.norm() > al * tol {
                self.bad(format!(
                    "status {}: ball joint {b} |w| {:.4} |a| {:.4} outside a limit",
                    c.status,
                    w.norm(),
                    a.norm()
                ));
            }
        }
        let q = Vector36::from_column_slice(&c.q);
        let x = Vector6::from_column_slice(&c.x);
        let res = self.model.phi(&q, &x).amax();
        if res.is_nan() || res > 1e-9 {
            self.bad(format!("status {}: residual {res:e}", c.status));
        }
        if let Some(p) = self.prev {
            for &b in balls {
                let turn = ball::turn(&ball_rot(&p, b), &ball_rot(c, b));
                let wp = ball_omega(&p, b);
                let rp = (turn - wp * DT).norm() / (0.5 * al * DT * DT);
                let rv = (ball_omega(c, b) - wp).norm() / (al * DT);
                self.max_pos_ratio = self.max_pos_ratio.max(rp);
                self.max_vel_ratio = self.max_vel_ratio.max(rv);
                if rp > tol || rv > tol {
                    self.bad(format!(
                        "status {} (previous {}): ball joint {b} step ratios {rp:.4} / {rv:.4}",
                        c.status, p.status
                    ));
                }
            }
            for i in 0..NQ {
                if in_ball(i) {
                    continue;
                }
                let mut d = c.q[i] - p.q[i];
                if i % 6 != 2 {
                    d = d.sin().atan2(d.cos());
                }
                let rp = (d - p.qd[i] * DT).abs() / (0.5 * l.qdd_max[i] * DT * DT);
                let rv = (c.qd[i] - p.qd[i]).abs() / (l.qdd_max[i] * DT);
                self.max_pos_ratio = self.max_pos_ratio.max(rp);
                self.max_vel_ratio = self.max_vel_ratio.max(rv);
                if rp > tol || rv > tol {
                    self.bad(format!(
                        "status {} (previous {}): joint {i} step ratios {rp:.4} / {rv:.4}",
                        c.status, p.status
                    ));
                }
            }
        }
        self.prev = Some(*c);
    }
}

fn tri(v: &[f64], b: usize) -> [f64; 3] {
    [v[b], v[b + 1], v[b + 2]]
}

/// The rotation of the ball joint starting at joint b in command c.
pub fn ball_rot(c: &JointCommand, b: usize) -> nalgebra::Matrix3<f64> {
    ball::rotation(tri(&c.q, b))
}

/// ω of the ball joint starting at joint b in command c.
pub fn ball_omega(c: &JointCommand, b: usize) -> nalgebra::Vector3<f64> {
    ball::omega(tri(&c.q, b), tri(&c.qd, b))
}

/// α of the ball joint starting at joint b in command c.
pub fn ball_alpha(c: &JointCommand, b: usize) -> nalgebra::Vector3<f64> {
    ball::alpha(tri(&c.q, b), tri(&c.qd, b), tri(&c.qdd, b))
}
