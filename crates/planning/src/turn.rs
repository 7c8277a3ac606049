//! The start turn of a plan that starts at rest on the robot's pose with φz free (a path job
//! submitted with the robot on its first waypoint): before the path, the motion layer turns φz
//! at rest at the first waypoint from the robot's φz to the plan's φz*(0) (`motiongen_motion`'s
//! `job.rs`). Which way round — and so through which cells of the map's first column — is part
//! of the plan like the path itself: turning the shorter way unseen went through a type-II
//! singularity (cond 5·10⁵ where the path's prediction was 52, issue 25).
//!
//! The turn is evaluated on the map's criterion: h = cond(J_x⁻¹) at (y0, φz) every
//! [`TURN_STEP_RAD`], +∞ where a joint leaves its position limit or a passive joint comes within
//! the planner's margin of its singular configuration (the cells the map excludes); a seeded
//! model's (an arm's) IK is continued along the turn from the robot's joints, the branch the turn
//! keeps. Cold code: allocation-free, but up to 3 600 IK and cond evaluations per way.

use crate::grid::WarmCond;
use crate::PlanModel;
use motiongen_kinematics::rotation::wrap_pi;
use nalgebra::{SVector, Vector5, Vector6};

/// φz spacing of the turn's samples, rad (0.1°; the map's rows are 1° apart).
pub const TURN_STEP_RAD: f64 = 0.1 * core::f64::consts::PI / 180.0;

/// A planned turn of φz at rest at the first waypoint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StartTurn {
    /// φz at its start (the robot's at submit), rad.
    pub from_rad: f64,
    /// φz at its end: the plan's φz*(0) + 2πk, the way round chosen, rad.
    pub to_rad: f64,
    /// Max h over the turn's samples (both ends included; +∞: a sample outside the limits).
    pub max_cond: f64,
}

/// Max h from `from` to `to` (rad) at the pose `y0`, sampled every [`TURN_STEP_RAD`] (module
/// docs); `seed`: the robot's joints at (y0, from) for a seeded model.
pub fn turn_max_cond<M: PlanModel<N>, const N: usize>(
    model: &M,
    y0: &Vector5<f64>,
    from: f64,
    to: f64,
    seed: &SVector<f64, N>,
    passive_margin_rad: f64,
) -> f64 {
    let cells = model.cells(passive_margin_rad);
    let mut wc = WarmCond::new();
    let mut seed = *seed;
    let n = ((to - from).abs() / TURN_STEP_RAD).ceil().max(1.0) as usize;
    let mut max = 0.0f64;
    for k in 0..=n {
        let phi = from + (to - from) * k as f64 / n as f64;
        let x = Vector6::new(y0[0], y0[1], y0[2], y0[3], y0[4], phi);
        let (h, q) = model.cell(&cells, &x, &seed, &mut wc);
        if !h.is_finite() {
            return f64::INFINITY;
        }
        if let Some(q) = q {
            seed = q;
        }
        max = max.max(h);
    }
    max
}

/// The turn from `from` to `phi0` (any multiple of 2π away) that keeps h lowest: the shorter way
/// round or the longer, whichever has the lower max h (ties: the shorter).
pub fn start_turn<M: PlanModel<N>, const N: usize>(
    model: &M,
    y0: &Vector5<f64>,
    from: f64,
    phi0: f64,
    seed: &SVector<f64, N>,
    passive_margin_rad: f64,
) -> StartTurn {
    let near = from + wrap_pi(phi0 - from);
    let far = if near >= from {
        near - core::f64::consts::TAU
    } else {
        near + core::f64::consts::TAU
    };
    let h_near = turn_max_cond(model, y0, from, near, seed, passive_margin_rad);
    let h_far = turn_max_cond(model, y0, from, far, seed, passive_margin_rad);
    let (to_rad, max_cond) = if h_far < h_near {
        (far, h_far)
    } else {
        (near, h_near)
    };
    StartTurn {
        from_rad: from,
        to_rad,
        max_cond,
    }
}
