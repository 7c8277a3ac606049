//! Target approaches: from the default initial pose, at the configured task speed where no
//! limit binds, ending in the reached state (TARGET_REACHED, 24, at the goal); every command checked.

use crate::common::*;
use motiongen_ipc::messages::SetpointMode;
use motiongen_motion::codes;

struct Outcome {
    /// Cycles until the goal was held.
    reached: Option<u64>,
    slowed: u64,
    /// SLOWED commands while no joint was above 60 % of its velocity limit in the last 150
    /// cycles (the feed's recovery time): slowing without a physical reason.
    slowed_unexplained: u64,
    last_code: u32,
}

fn approach(rig: &mut Rig, goal: [f64; 5], max_cycles: u64) -> Outcome {
    let y = y_mm_deg(goal);
    let start = rig.cycle;
    let mut out = Outcome {
        reached: None,
        slowed: 0,
        slowed_unexplained: 0,
        last_code: 0,
    };
    let lim = model().joint_limits();
    let mut last_busy = 0u64;
    for k in 0..max_cycles {
        let sp = setpoint(rig.cycle + 1, SetpointMode::Target, y);
        let code = rig.step(Some(&sp));
        let vf = (0..36)
            .map(|i| rig.cmd.qd[i].abs() / lim.qd_max[i])
            .fold(0.0, f64::max);
        if vf > 0.6 {
            last_busy = k;
        }
        out.slowed += (code == codes::SLOWED) as u64;
        out.slowed_unexplained += (code == codes::SLOWED && k > last_busy + 150) as u64;
        out.last_code = code;
        let ty = rig.ctl.task_y();
        if code == codes::TARGET_REACHED && (0..5).all(|i| ty[i] == y[i]) {
            out.reached = Some(rig.cycle - start);
            return out;
        }
    }
    out
}

#[test]
fn a_free_target_is_reached_at_the_configured_speed_and_then_holds() {
    let mut rig = Rig::new();
    // 60 mm in x and 10° in φx from the default pose: the slowest axis is x at 100 mm/s.
    let o = approach(&mut rig, [10.0, 40.0, 700.0, 35.0, 0.0], 10_000);
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
    let cycles = o.reached.unwrap_or_else(|| {
        panic!(
            "not reached: last {} slowed {} y {:?}",
            o.last_code,
            o.slowed,
            rig.ctl.task_y().as_slice()
        )
    });
    // S-curve duration at the configured limits: D/v + T_a + T_j = 0.6 s + 0.05 s + 0.03 s.
    // The passive joints near this pose reach their velocity limits at 100 mm/s, so the feed
    // slows the approach there — and only there.
    let expected = 680.0;
    eprintln!(
        "{cycles} cycles (unlimited: {expected}), {} slowed",
        o.slowed
    );
    assert_eq!(
        o.slowed_unexplained, 0,
        "slowed with every joint below 60 % of its limit"
    );
    assert!((cycles as f64) < 3.0 * expected, "{cycles} cycles");
    // Re-sending the reached goal keeps holding it (no new approach, status TARGET_REACHED).
    let y = y_mm_deg([10.0, 40.0, 700.0, 35.0, 0.0]);
    for _ in 0..500 {
        let sp = setpoint(rig.cycle + 1, SetpointMode::Target, y);
        assert_eq!(rig.step(Some(&sp)), codes::TARGET_REACHED);
    }
    // A hold request there: the same pose, but no longer a reached target (21).
    let sp = setpoint(rig.cycle + 1, SetpointMode::Hold, y);
    assert_eq!(rig.step(Some(&sp)), codes::HOLDING);
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
}

#[test]
fn a_target_past_a_passive_singularity_never_crawls_forever() {
    // Issue 13's case: the way to (20, 0, 700 mm, 0°, 20°) takes leg 3's spherical joint to
    // q5 ≈ 177° (its model's singularity is at 180°). Every command stays inside the output
    // invariant; the approach either arrives or is refused with a named reason — it does not
    // crawl at 2 % of v_max for ever.
    let mut rig = Rig::new();
    let o = approach(&mut rig, [20.0, 0.0, 700.0, 0.0, 20.0], 30_000);
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
    assert!(
        o.reached.is_some()
            || matches!(
                o.last_code,
                codes::REJECT_UNSAFE | codes::REJECT_WORKSPACE_PHI_Z | codes::REJECT_STOPPING_POINT
            ),
        "neither reached nor refused: last status {}, {} slowed",
        o.last_code,
        o.slowed
    );
}
