//! The daemon's path-job planner for every robot it drives (the hexapod, 6R arms): a
//! [`JobRequest`] (ABI 5) turned into a [`motiongen_planning::Plan`] for the motion layer
//! (`motiongen_motion`'s `job.rs`).
//!
//! The plan starts where the robot is at submit ([`with_approach`]): the approach to the
//! path's first waypoint is the plan's first segment, its φz planned with the rest (fixed to
//! the robot's φz at its start); a robot already on the first waypoint gets a free start φz,
//! turned at rest — that turn planned over the map too ([`motiongen_planning::turn`]: the way
//! round with the lower max h, or no turn at all where starting at the robot's φz is better) and
//! included in the reply's predicted max cond; a job with a fixed start φz is planned from its
//! first waypoint and the motion layer approaches it itself.
//!
//! An arm is planned from the branch it is on ([`motiongen_planning::model`] module docs): its
//! joints at submit ([`JobContext::theta`]), continued along the straight line in x to the
//! plan's first pose at the current φz (what the motion layer's target approach does) where the
//! plan does not start at the robot's pose. A first waypoint the continuation does not reach is
//! refused as unreachable (`JOB_UNREACHABLE`).
//!
//! Cold code: runs on the daemon's job thread (never the loop), allocates and takes seconds
//! (the planner's map and DP). It checks what the job thread's generic checks do not: finite
//! numbers, limits that are positive and within the daemon's `[motion]` task limits, and — via
//! the planner — that every waypoint is reachable and a plan inside every joint limit exists.
//!
//! **Bounds** (DESIGN.md §9, docs/ABI.md "Path jobs"): a path whose unstretched timing needs
//! more than [`MAX_JOB_SAMPLES`] samples at the loop period is refused (`JOB_TOO_LONG`) from
//! its S-curve timing alone (O(waypoints), before the planner allocates anything); the planner
//! holds the same bound on the approach-extended and stretched timings of every round
//! (`PlanOptions::max_samples`) and gives up after `[jobs] max_planning_time_ms`
//! (`PlanOptions::max_planning_time_s`, checked inside its loops: `JOB_PLAN_TIMEOUT`).

use motiongen_daemon::{JobContext, JobPlanner, Planned};
use motiongen_ipc::codes;
use motiongen_ipc::{
    JobFlags, JobReply, JobRequest, MAX_JOB_PLANNING_MS, MAX_JOB_SAMPLES, MAX_JOB_SEGMENTS,
};
use motiongen_kinematics::hexapod::{HexapodModel, NQ};
use motiongen_kinematics::serial::{SerialModel, N_JOINTS};
use motiongen_motion::JobPlan;
use motiongen_planning::turn::{start_turn, StartTurn};
use motiongen_planning::{
    continue_joints, plan_from, PathSpec, Plan, PlanError, PlanModel, PlanOptions, StartJoints,
};
use nalgebra::{SVector, Vector5, Vector6};

/// The planner options of a daemon job: the defaults with 10 % headroom on every q̇/q̈ limit
/// (`limit_margin` 0.9) for the local layer's corrections around the plan (the reference law's
/// feedback, feed ramps). With the default 0.98 the whole milling path at 10 ms timing failed
/// at the end of segment 0: a passive joint's velocity change over one sample at 1.015× its
/// q̈_max·dt, with φz within 3e-5 rad of the plan (test `crates/motion` `it::job::the_whole_*`).
pub fn job_plan_options() -> PlanOptions {
    PlanOptions {
        limit_margin: 0.9,
        ..PlanOptions::default()
    }
}

/// Largest step of the continuation of an arm's joints to the plan's first pose: m, rad.
pub const CONTINUE_STEP_M: f64 = 5e-3;
pub const CONTINUE_STEP_RAD: f64 = 1.0 * core::f64::consts::PI / 180.0;

/// Plans path jobs for one robot with the daemon's task limits.
pub struct PathJobPlanner<M: PlanModel<N>, const N: usize> {
    model: M,
    task_v_max: Vector5<f64>,
    dt_s: f64,
    options: PlanOptions,
}

/// The hexapod's job planner.
pub type HexapodJobPlanner = PathJobPlanner<HexapodModel, NQ>;
/// A 6R arm's job planner.
pub type ArmJobPlanner = PathJobPlanner<SerialModel, N_JOINTS>;

impl<M: PlanModel<N>, const N: usize> PathJobPlanner<M, N> {
    /// A planner for `model` whose paths may not exceed `task_v_max` (the `[motion]` limits),
    /// sampled at `dt_s` (the loop period).
    /// Bounded by [`MAX_JOB_SAMPLES`] and [`MAX_JOB_PLANNING_MS`].
    pub fn new(model: &M, task_v_max: Vector5<f64>, dt_s: f64) -> Self {
        Self {
            model: *model,
            task_v_max,
            dt_s,
            options: PlanOptions {
                max_samples: MAX_JOB_SAMPLES,
                max_planning_time_s: f64::from(MAX_JOB_PLANNING_MS) * 1e-3,
                ..job_plan_options()
            },
        }
    }

    /// The same planner giving up after `ms` of planning (`[jobs] max_planning_time_ms`;
    /// clamped to 1..=[`MAX_JOB_PLANNING_MS`]).
    pub fn with_max_planning_time_ms(mut self, ms: u32) -> Self {
        self.options.max_planning_time_s = f64::from(ms.clamp(1, MAX_JOB_PLANNING_MS)) * 1e-3;
        self
    }

    /// The planner options in use.
    pub fn options(&self) -> &PlanOptions {
        &self.options
    }

    /// The path of a submit request (SI), or the reason it is refused.
    pub fn path_of(&self, req: &JobRequest) -> Result<(PathSpec, Option<f64>), u32> {
        let n = req.n_waypoints as usize;
        let waypoints: Vec<Vector5<f64>> = (0..n)
            .filter_map(|k| req.waypoint(k))
            .map(Vector5::from)
            .collect();
        if waypoints.len() != n || n < 2 {
            return Err(codes::JOB_WAYPOINT_COUNT);
        }
        let hints: Vec<f64> = if req.flags & JobFlags::PHI_Z_HINTS != 0 {
            req.phi_z_hints[..n].to_vec()
        } else {
            vec![0.0; n]
        };
        let fixed = req.flags & JobFlags::FIXED_START_PHI_Z != 0;
        let numbers = [req.v_max_m_s, req.v_max_rad_s, req.t_acc_s, req.t_jerk_s];
        let finite = waypoints.iter().all(|w| w.iter().all(|v| v.is_finite()))
            && hints.iter().all(|v| v.is_finite())
            && numbers.iter().all(|v| v.is_finite())
            && (!fixed || req.start_phi_z.is_finite());
        if !finite {
            return Err(codes::JOB_NON_FINITE);
        }
        let v_lin = self.task_v_max.fixed_rows::<3>(0).min();
        let v_rot = self.task_v_max.fixed_rows::<2>(3).min();
        if numbers.iter().any(|v| *v <= 0.0)
            || req.v_max_m_s > v_lin * (1.0 + 1e-12)
            || req.v_max_rad_s > v_rot * (1.0 + 1e-12)
            || req.t_acc_s > 60.0
            || req.t_jerk_s > 60.0
        {
            return Err(codes::JOB_BAD_LIMITS);
        }
        let path = PathSpec {
            waypoints,
            phi_z_hints_rad: hints,
            v_max_m_s: req.v_max_m_s,
            v_max_rad_s: req.v_max_rad_s,
            t_acc_s: req.t_acc_s,
            t_jerk_s: req.t_jerk_s,
            dt_s: self.dt_s,
        };
        if estimated_samples(&path)? > self.options.max_samples {
            return Err(codes::JOB_TOO_LONG);
        }
        Ok((path, fixed.then_some(req.start_phi_z)))
    }

    /// A seeded model's (an arm's) joints at `w0` with the robot's φz: its joints at submit
    /// (θ = q) continued along the straight line from its pose (module docs). None for an
    /// unseeded model, and where the continuation fails (`plan_from` then refuses an arm's path
    /// without joints: `NoStartJoints`).
    pub fn start_joints(&self, now: &JobContext, w0: &Vector5<f64>) -> Option<StartJoints<N>> {
        if !M::SEEDED || N != 6 || M::ACTUATED != [0, 1, 2, 3, 4, 5] {
            return None;
        }
        let q_now = SVector::<f64, N>::from_fn(|i, _| now.theta[i]);
        let x_now = Vector6::from(now.x);
        let x0 = Vector6::new(w0[0], w0[1], w0[2], w0[3], w0[4], now.x[5]);
        let q = continue_joints(
            &self.model,
            &x_now,
            &q_now,
            &x0,
            CONTINUE_STEP_M,
            CONTINUE_STEP_RAD,
        )?;
        Some(StartJoints {
            q,
            phi_z_rad: now.x[5],
        })
    }

    /// [`plan_from`] with the robot's start joints for `path`'s first waypoint, with what is
    /// left of the job's planning time since `t0` (the fallback plan shares one bound).
    fn plan_path(
        &self,
        path: &PathSpec,
        start: Option<f64>,
        now: &JobContext,
        t0: std::time::Instant,
    ) -> Result<motiongen_planning::Plan, PlanError> {
        let left = self.options.max_planning_time_s - t0.elapsed().as_secs_f64();
        if left <= 0.0 {
            return Err(PlanError::TimeLimit);
        }
        let opts = PlanOptions {
            max_planning_time_s: left,
            ..self.options
        };
        let joints = self.start_joints(now, &path.waypoints[0]);
        plan_from(&self.model, path, start, joints.as_ref(), &opts)
    }
}

/// The samples a plan of `path` holds at least: its unstretched S-curve timing (the one the
/// client's `v_max`, `t_acc`, `t_jerk` give; the planner only stretches it) at the sample
/// time, without the approach. O(waypoints): no sample is computed or allocated. `Err` is
/// `JOB_BAD_LIMITS` for limits the timing refuses.
pub fn estimated_samples(path: &PathSpec) -> Result<usize, u32> {
    let ones = vec![1.0; path.waypoints.len().saturating_sub(1)];
    let timing = path.timing(&ones).map_err(job_code)?;
    Ok(motiongen_planning::verify::sample_count(&timing, path.dt_s))
}

impl<M: PlanModel<N>, const N: usize> PathJobPlanner<M, N> {
    /// A plan `p` of `path` with a free start φz, for a robot at rest on its first waypoint:
    /// the turn of φz there at rest from the robot's φz to φz*(0), the way round with the lower
    /// max h ([`motiongen_planning::turn`]). Where that turn's max h exceeds the path's, the
    /// path is also planned from the robot's φz (no turn) and the plan with the lower max h
    /// over turn and path is taken. The turn is stored in the plan (the motion layer turns
    /// that way) and returned.
    fn with_start_turn(
        &self,
        path: &PathSpec,
        p: Plan,
        now: &JobContext,
        t0: std::time::Instant,
    ) -> (Plan, Option<StartTurn>) {
        let y0 = &path.waypoints[0];
        let from = now.x[5];
        let seed = self.start_joints(now, y0).map_or(SVector::zeros(), |j| j.q);
        let margin = self.options.passive_margin_deg.to_radians();
        let turn = start_turn(&self.model, y0, from, p.start_phi_z_rad, &seed, margin);
        let (mut p, turn) = if turn.max_cond > p.max_cond {
            match self.plan_path(path, Some(from), now, t0) {
                Ok(q) if q.limit_violations == 0 && q.max_cond < turn.max_cond => {
                    let none = start_turn(&self.model, y0, from, q.start_phi_z_rad, &seed, margin);
                    tracing::info!(
                        turn_max_cond = turn.max_cond,
                        max_cond = q.max_cond,
                        "the start turn costs more than starting at the robot's phi_z: planned from there"
                    );
                    (q, none)
                }
                _ => (p, turn),
            }
        } else {
            (p, turn)
        };
        p.start_turn = Some(turn);
        (p, Some(turn))
    }
}

/// The job result code of a planner error.
pub fn job_code(e: PlanError) -> u32 {
    match e {
        PlanError::EmptyPath | PlanError::TooFewWaypoints | PlanError::HintsMismatch => {
            codes::JOB_WAYPOINT_COUNT
        }
        PlanError::NonFiniteWaypoint | PlanError::NonFiniteStart => codes::JOB_NON_FINITE,
        PlanError::InvalidLimits => codes::JOB_BAD_LIMITS,
        PlanError::UnreachableWaypoint | PlanError::StartInfeasible | PlanError::NoStartJoints => {
            codes::JOB_UNREACHABLE
        }
        PlanError::TooManySamples => codes::JOB_TOO_LONG,
        PlanError::TimeLimit => codes::JOB_PLAN_TIMEOUT,
        PlanError::NoFeasiblePath | PlanError::InvalidOptions | PlanError::NotMultipoint => {
            codes::JOB_NO_PLAN
        }
    }
}

/// Where a path is planned from: the job's own fixed start φz (the motion layer approaches the
/// first waypoint itself); the robot's pose at submit with its φz, prepended as the approach
/// segment; or, when the robot is on the first waypoint already, that waypoint with φz free
/// (the motion layer turns φz there at rest before the path starts).
/// Returns the path to plan, its start φz, and (from the current pose, approach prepended).
pub fn with_approach(
    mut path: PathSpec,
    fixed: Option<f64>,
    now: &JobContext,
) -> (PathSpec, Option<f64>, bool, bool) {
    if fixed.is_some() {
        return (path, fixed, false, false);
    }
    let here = Vector5::new(now.x[0], now.x[1], now.x[2], now.x[3], now.x[4]);
    if (here - path.waypoints[0]).amax() <= 1e-9 {
        // On the first waypoint: φz free (the motion layer turns it there at rest).
        return (path, None, true, false);
    }
    path.waypoints.insert(0, here);
    let h0 = path.phi_z_hints_rad[0];
    path.phi_z_hints_rad.insert(0, h0);
    (path, Some(now.x[5]), true, true)
}

impl<M: PlanModel<N>, const N: usize> JobPlanner for PathJobPlanner<M, N> {
    fn plan(&mut self, req: &JobRequest, now: &JobContext) -> Result<Planned, u32> {
        let t0 = std::time::Instant::now();
        let (path, fixed) = self.path_of(req)?;
        let finite_now = now.x.iter().all(|v| v.is_finite());
        if fixed.is_none() && !finite_now {
            return Err(codes::JOB_WRONG_STATE);
        }
        let (planned, start, from_current_pose, approach_segment) =
            with_approach(path.clone(), fixed, now);
        // A waypoint in the gimbal lock or outside the workspace: the planner's reachability
        // check refuses it (JOB_UNREACHABLE).
        let first = self.plan_path(&planned, start, now, t0);
        // (A plan from the robot's pose that leaves a joint limit is treated like none: seen
        // for milling segments 0–1 submitted with the robot at rest on waypoint 1 — 287
        // samples up to 1.8× a limit with the approach prepended.)
        let first = match first {
            Ok(p) if approach_segment && p.limit_violations > 0 => {
                tracing::info!(
                    job_id = req.job_id,
                    violations = p.limit_violations,
                    "the plan from the current pose leaves a joint limit"
                );
                Err(PlanError::NoFeasiblePath)
            }
            other => other,
        };
        let (p, from_current_pose, approach_segment) = match first {
            Err(PlanError::NoFeasiblePath | PlanError::StartInfeasible) if approach_segment => {
                // No plan from the robot's pose and φz: plan the path from its first waypoint
                // with φz free; the motion layer approaches it (target approach, then φz
                // turned at rest).
                tracing::info!(
                    job_id = req.job_id,
                    "no plan from the current pose; planning from the first waypoint"
                );
                let p = self.plan_path(&path, None, now, t0);
                (p, false, false)
            }
            other => (other, from_current_pose, approach_segment),
        };
        let p = p.map_err(|e| {
            tracing::warn!(job_id = req.job_id, error = ?e, start_phi_z = ?start, pose = ?now.x, at_rest = now.at_rest, "path job refused by the planner");
            job_code(e)
        })?;
        if p.limit_violations > 0 {
            tracing::warn!(
                job_id = req.job_id,
                violations = p.limit_violations,
                max_limit_ratio = p.max_limit_ratio,
                "path job refused: no plan inside every joint limit"
            );
            return Err(codes::JOB_NO_PLAN);
        }
        let (p, turn) = if from_current_pose && !approach_segment && start.is_none() {
            self.with_start_turn(&path, p, now, t0)
        } else {
            (p, None)
        };
        let mut reply = JobReply::to(req, 0);
        reply.planned_duration_s = p.duration_s;
        reply.planning_time_s = p.planning_time_s;
        // The path's segments (the approach's is not one of them).
        let segs = &p.max_cond_per_segment[usize::from(approach_segment)..];
        let n = segs.len().min(MAX_JOB_SEGMENTS);
        reply.n_segments = n as u32;
        reply.max_cond_per_segment[..n].copy_from_slice(&segs[..n]);
        // The path's segments and the start turn at rest before them (module docs).
        reply.predicted_max_cond = segs
            .iter()
            .fold(turn.map_or(0.0, |t| t.max_cond), |m: f64, v| m.max(*v));
        tracing::info!(
            job_id = req.job_id,
            duration_s = p.duration_s,
            max_cond = p.max_cond,
            planning_time_s = p.planning_time_s,
            "path job planned"
        );
        Ok(Planned {
            plan: Box::new(JobPlan {
                plan: p,
                from_current_pose,
                approach_segment,
            }),
            reply,
        })
    }
}
