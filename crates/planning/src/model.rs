//! What the planner needs of a robot ([`PlanModel`]), for the 6-UPS hexapod (closed-form IK,
//! the map's leg-length fast path) and for 6R arms (IK by Newton from a nearby joint vector:
//! the map is computed by continuation and keeps every cell's joints, [`SeedMap`], as the IK
//! seed of the plan samples near it).
//!
//! Cold code (the planner's), but every method here is a pure function of fixed-size values:
//! no allocation except [`SeedMap`]'s table, no I/O.
//!
//! # Why the arm's map keeps joints
//! An arm's IK has up to eight branches at one pose; the seeded Newton iteration returns the
//! one nearest its seed. The daemon's motion layer seeds it with the previous command, so the
//! robot stays on the branch it is on. The planner must predict that branch at every sample:
//! it continues the IK from the robot's joints at the path's first pose along φz over the first
//! column (both ways round), then along each φz row over the path's columns, each cell seeded
//! with its predecessor (a cell whose solution is more than one radian from its seed on some
//! joint, `PointingModel::same_branch`, is excluded and not used as a seed). A plan sample is
//! then solved from the nearest cell's joints: its φz is at most half a row and its s half a
//! column from there.

use crate::grid::{CellEvaluator, WarmCond};
use motiongen_kinematics::hexapod::{HexapodModel, HexapodPose, NQ as HEX_NQ};
use motiongen_kinematics::pointing::{ArmPose, PointingModel};
use motiongen_kinematics::serial::{SerialModel, N_JOINTS};
use motiongen_kinematics::KinError;
use nalgebra::{SVector, Vector6};

/// q̇, q̈ and the velocity-product term J̃̇x⁻¹ẋ of one sample.
pub type JointMotion<const N: usize> = (SVector<f64, N>, SVector<f64, N>, SVector<f64, N>);

/// A robot the planner can plan for (module docs). `N`: joint coordinates, passive ones
/// included.
pub trait PlanModel<const N: usize>: PointingModel<N> {
    /// The IK needs a nearby joint vector: the map is computed by continuation from the start
    /// joints and keeps each cell's joints ([`SeedMap`]).
    const SEEDED: bool;
    /// The map's per-plan evaluator state.
    type Cells: Sync;
    /// The evaluator, with `passive_margin_rad` to the passive joints' singular configurations
    /// (hexapod; ignored by arms).
    fn cells(&self, passive_margin_rad: f64) -> Self::Cells;
    /// h at x, +∞ where the IK fails or a joint is outside its position limit; `seed`: the
    /// joints of a neighbouring cell (ignored by a closed-form IK). The joints found, where a
    /// seeded IK converged on the seed's branch (inside the limits or not: the next cell's seed);
    /// None otherwise and for unseeded models.
    fn cell(
        &self,
        cells: &Self::Cells,
        x: &Vector6<f64>,
        seed: &SVector<f64, N>,
        wc: &mut WarmCond,
    ) -> (f64, Option<SVector<f64, N>>);
    /// The IK of a plan sample (the hexapod's joint axes in closed form, the arm's Newton from
    /// `seed`).
    fn plan_ik(&self, x: &Vector6<f64>, seed: &SVector<f64, N>) -> Result<Self::Pose, KinError>;
    /// q̇ at φ̇z = 0 for the task rate `xd` (its φ̇z ignored) and ∂q/∂φz (the sixth column of
    /// J̃x⁻¹): what the per-cell φ̇z intervals need. None where the Jacobian is singular.
    fn qd_and_phiz_column(
        &self,
        pose: &Self::Pose,
        xd: &Vector6<f64>,
    ) -> Option<([f64; N], [f64; N])>;
    /// q̇, q̈ = J̃x⁻¹ẍ + J̃̇x⁻¹ẋ and J̃̇x⁻¹ẋ of a sample.
    fn joint_motion_of(
        &self,
        pose: &Self::Pose,
        xd: &Vector6<f64>,
        xdd: &Vector6<f64>,
    ) -> Result<JointMotion<N>, KinError>;
}

impl PlanModel<HEX_NQ> for HexapodModel {
    const SEEDED: bool = false;
    type Cells = CellEvaluator;
    fn cells(&self, passive_margin_rad: f64) -> CellEvaluator {
        CellEvaluator::with_passive_margin(self, passive_margin_rad)
    }
    fn cell(
        &self,
        cells: &CellEvaluator,
        x: &Vector6<f64>,
        _seed: &SVector<f64, HEX_NQ>,
        wc: &mut WarmCond,
    ) -> (f64, Option<SVector<f64, HEX_NQ>>) {
        (cells.h(x, wc), None)
    }
    fn plan_ik(
        &self,
        x: &Vector6<f64>,
        _seed: &SVector<f64, HEX_NQ>,
    ) -> Result<HexapodPose, KinError> {
        self.ik_closed_axes(x)
    }
    fn qd_and_phiz_column(
        &self,
        pose: &HexapodPose,
        xd: &Vector6<f64>,
    ) -> Option<([f64; HEX_NQ], [f64; HEX_NQ])> {
        crate::grid::hexapod_qd_and_phiz_column(pose, xd)
    }
    fn joint_motion_of(
        &self,
        pose: &HexapodPose,
        xd: &Vector6<f64>,
        xdd: &Vector6<f64>,
    ) -> Result<JointMotion<HEX_NQ>, KinError> {
        self.joint_motion(pose, xd, xdd)
    }
}

impl PlanModel<N_JOINTS> for SerialModel {
    const SEEDED: bool = true;
    /// Nothing: the arm's limits are the model's own (`SerialModel::q_inside_limits`).
    type Cells = ();
    fn cells(&self, _passive_margin_rad: f64) {}
    fn cell(
        &self,
        _cells: &(),
        x: &Vector6<f64>,
        seed: &Vector6<f64>,
        wc: &mut WarmCond,
    ) -> (f64, Option<Vector6<f64>>) {
        let Ok(pose) = self.ik_near(x, seed) else {
            return (f64::INFINITY, None);
        };
        if !Self::same_branch(&pose.q, seed) {
            return (f64::INFINITY, None);
        }
        let h = if self.q_inside_limits(&pose.q) {
            wc.cond(&pose.jx)
        } else {
            f64::INFINITY
        };
        (h, Some(pose.q))
    }
    fn plan_ik(&self, x: &Vector6<f64>, seed: &Vector6<f64>) -> Result<ArmPose, KinError> {
        self.ik_near(x, seed)
    }
    fn qd_and_phiz_column(
        &self,
        pose: &ArmPose,
        xd: &Vector6<f64>,
    ) -> Option<([f64; N_JOINTS], [f64; N_JOINTS])> {
        // J_x·[q̇ ∂q/∂φz] = [(ẏ, 0) e₆].
        let rhs = nalgebra::SMatrix::<f64, 6, 2>::from_columns(&[
            Vector6::new(xd[0], xd[1], xd[2], xd[3], xd[4], 0.0),
            Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 1.0),
        ]);
        let sol = pose.jx.lu().solve(&rhs)?;
        if !sol.iter().all(|v| v.is_finite()) {
            return None;
        }
        Some((
            core::array::from_fn(|i| sol[(i, 0)]),
            core::array::from_fn(|i| sol[(i, 1)]),
        ))
    }
    fn joint_motion_of(
        &self,
        pose: &ArmPose,
        xd: &Vector6<f64>,
        xdd: &Vector6<f64>,
    ) -> Result<JointMotion<N_JOINTS>, KinError> {
        let r = self.joint_rates(pose, xd)?;
        Ok((r.qd, r.jtilde_inv * xdd + r.qdd_vp, r.qdd_vp))
    }
}

/// The joints the map found at each cell (seeded models; empty otherwise), the IK seeds of the
/// plan samples (module docs).
#[derive(Clone, Debug, Default)]
pub struct SeedMap<const N: usize> {
    /// Path coordinate of each column.
    pub s: Vec<f64>,
    /// φz of the first row and the row spacing, rad.
    pub phi0_rad: f64,
    pub step_rad: f64,
    /// Rows per column.
    pub n_phi: usize,
    /// Joints per cell, row-major as `CondGrid::h`; NaN where the IK did not converge on branch.
    pub q: Vec<SVector<f64, N>>,
}

/// Rows searched either side of a sample's nearest row for a cell with joints.
const SEED_SEARCH_ROWS: usize = 3;

impl<const N: usize> SeedMap<N> {
    /// No seeds (an unseeded model).
    pub fn none() -> Self {
        Self {
            s: Vec::new(),
            phi0_rad: 0.0,
            step_rad: 1.0,
            n_phi: 0,
            q: Vec::new(),
        }
    }

    /// Whether the map holds seeds.
    pub fn is_empty(&self) -> bool {
        self.q.is_empty()
    }

    /// The joints of cell (i, j), if it has any.
    pub fn at(&self, i: usize, j: usize) -> Option<&SVector<f64, N>> {
        self.q
            .get(i * self.n_phi + j)
            .filter(|q| q.iter().all(|v| v.is_finite()))
    }

    /// The joints of the cell of column `i` nearest row `j` (within `reach` rows either way)
    /// that has any.
    pub fn nearest_in_column(&self, i: usize, j: usize, reach: usize) -> Option<&SVector<f64, N>> {
        (0..=reach)
            .flat_map(|d| [j.checked_sub(d), (j + d < self.n_phi).then_some(j + d)])
            .flatten()
            .find_map(|jj| self.at(i, jj))
    }

    /// The seed of a sample at path coordinate `s` and φz `phi_rad`: the joints of the nearest
    /// cell that has any (nearest column, then the nearest row within [`SEED_SEARCH_ROWS`],
    /// then the neighbouring columns); zeros for an empty map (an unseeded model ignores them),
    /// NaN where no cell nearby has joints (the IK then fails and the sample counts as outside
    /// a limit).
    pub fn near(&self, s: f64, phi_rad: f64) -> SVector<f64, N> {
        if self.is_empty() {
            return SVector::zeros();
        }
        let n_s = self.s.len();
        let i = self.s.partition_point(|&c| c < s).min(n_s - 1);
        let i = if i > 0 && (s - self.s[i - 1]) < (self.s[i] - s) {
            i - 1
        } else {
            i
        };
        let jf = ((phi_rad - self.phi0_rad) / self.step_rad).round();
        let j = if jf.is_finite() {
            jf.clamp(0.0, (self.n_phi - 1) as f64) as usize
        } else {
            0
        };
        [Some(i), i.checked_sub(1), (i + 1 < n_s).then_some(i + 1)]
            .into_iter()
            .flatten()
            .find_map(|ii| self.nearest_in_column(ii, j, SEED_SEARCH_ROWS))
            .copied()
            .unwrap_or(SVector::from_element(f64::NAN))
    }
}

/// The joints at `x_to`, continued from `q_from` at `x_from` along the straight line in x in
/// steps of at most `max_step_m` and `max_step_rad` (each solved from the last): the branch a
/// motion along that line keeps (a target approach). None where a step's IK fails or leaves
/// the branch. A closed-form model returns its IK at `x_to`.
pub fn continue_joints<M: PlanModel<N>, const N: usize>(
    model: &M,
    x_from: &Vector6<f64>,
    q_from: &SVector<f64, N>,
    x_to: &Vector6<f64>,
    max_step_m: f64,
    max_step_rad: f64,
) -> Option<SVector<f64, N>> {
    let d = x_to - x_from;
    let lin = d.fixed_rows::<3>(0).norm() / max_step_m;
    let ang = d.fixed_rows::<3>(3).amax() / max_step_rad;
    let steps = lin.max(ang).ceil();
    if !steps.is_finite() || steps > 1e6 {
        return None;
    }
    let steps = (steps as usize).max(1);
    let mut q = *q_from;
    for k in 1..=steps {
        let x = x_from + d * (k as f64 / steps as f64);
        let pose = model.plan_ik(&x, &q).ok()?;
        let qn = *M::pose_q(&pose);
        if M::SEEDED && !M::same_branch(&qn, &q) {
            return None;
        }
        q = qn;
    }
    Some(q)
}
