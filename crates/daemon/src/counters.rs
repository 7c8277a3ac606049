//! Shared, preallocated counters and latency histograms of a running daemon, and their
//! snapshot into the [`DaemonStatus`] record.
//!
//! Every field has exactly one writing thread (noted per field) and is written with relaxed
//! load + store, so the loop never executes a locked read-modify-write and never waits for a
//! reader. Readers (telemetry) see each value atomically but not a consistent cut across fields;
//! the final status, taken after all writers have stopped, is exact.

use crate::histogram::AtomicHistogram;
use core::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering::Relaxed};
use motiongen_ipc::{DaemonStatus, ABI_VERSION};

/// Add one to a single-writer counter.
#[inline]
pub(crate) fn bump(c: &AtomicU64) {
    c.store(c.load(Relaxed).wrapping_add(1), Relaxed);
}

/// Add `n` to a single-writer counter.
#[inline]
pub(crate) fn add(c: &AtomicU64, n: u64) {
    c.store(c.load(Relaxed).wrapping_add(n), Relaxed);
}

/// Counters and histograms shared by the daemon's threads (see the module docs).
#[derive(Default)]
pub struct Counters {
    // --- written by the loop thread ---
    /// Periods elapsed (executed or skipped).
    pub cycles: AtomicU64,
    /// Controller steps executed.
    pub steps: AtomicU64,
    /// Periods skipped.
    pub skipped_periods: AtomicU64,
    /// Commands dropped because the hand-off queue was full.
    pub command_drops: AtomicU64,
    /// Overruns caused by a late wake-up.
    pub overruns_wakeup: AtomicU64,
    /// Overruns caused by compute time.
    pub overruns_compute: AtomicU64,
    /// Deadline misses: late periods (`overruns_wakeup + overruns_compute`) + skipped periods.
    pub deadline_misses: AtomicU64,
    /// Late periods executed back-to-back.
    pub catch_up_cycles: AtomicU64,
    /// Setpoints accepted.
    pub setpoints_accepted: AtomicU64,
    /// Setpoints rejected: wrong ABI version.
    pub rejected_abi: AtomicU64,
    /// Setpoints rejected: sequence not increasing.
    pub rejected_sequence: AtomicU64,
    /// Setpoints rejected: unknown mode.
    pub rejected_mode: AtomicU64,
    /// Setpoints rejected: non-finite values.
    pub rejected_non_finite: AtomicU64,
    /// Id of the newest stream accepted (+1 per new stream).
    pub stream_id: AtomicU64,
    /// Track streams ended by their end-of-stream flag.
    pub stream_ends: AtomicU64,
    /// Setpoints ignored: from another publisher than the live stream's.
    pub rejected_publisher: AtomicU64,
    /// Valid setpoints superseded within one cycle.
    pub setpoints_superseded: AtomicU64,
    /// Subscriber receive errors.
    pub receive_errors: AtomicU64,
    /// Stale-stream events.
    pub stale_events: AtomicU64,
    /// Log events dropped (queue full).
    pub log_drops: AtomicU64,
    /// Last accepted setpoint sequence.
    pub last_setpoint_sequence: AtomicU64,
    /// Last produced command sequence.
    pub last_command_sequence: AtomicU64,
    /// Period index of the most recent cycle; advances while the loop is alive.
    pub heartbeat: AtomicU64,
    /// Current [`motiongen_ipc::DaemonState`] code.
    pub state: AtomicU32,
    /// Status code of the controller's most recent step.
    pub controller_status: AtomicU32,
    /// Wake-up latency, ns.
    pub wakeup: AtomicHistogram,
    /// Compute time, ns.
    pub compute: AtomicHistogram,
    // --- written by the publisher thread ---
    /// Commands sent.
    pub commands_published: AtomicU64,
    /// Loan/send failures.
    pub publish_errors: AtomicU64,
    /// Enqueue → sent latency, ns.
    pub handoff: AtomicHistogram,
    // --- written once at start-up ---
    /// [`motiongen_ipc::RtFlags`] granted.
    pub rt_flags: AtomicU32,
    /// Loop period, ns.
    pub period_ns: AtomicU64,
    /// Set by the loop thread when it has left its loop.
    pub loop_done: AtomicBool,
    // --- path job: the loop's job (written by the loop thread) ---
    /// Id of the job the controller holds (0 = none).
    pub job_id: AtomicU64,
    /// Its [`motiongen_ipc::JobState`] code.
    pub job_state: AtomicU32,
    /// Its result code (`codes::JOB_*`).
    pub job_result: AtomicU32,
    /// Path parameter s, f64 bits.
    pub job_s: AtomicU64,
    /// Remaining time at the current feed, s, f64 bits.
    pub job_remaining_s: AtomicU64,
    /// Feed in effect, f64 bits.
    pub job_feed: AtomicU64,
    /// Pose x of the last command (f64 bits), for the job thread's planner.
    pub cmd_x: [AtomicU64; 6],
    /// Actuated joints θ of the last command (f64 bits), for the job thread's planner (an
    /// arm's IK branch).
    pub cmd_theta: [AtomicU64; 6],
    /// The last command was at rest (every joint velocity and acceleration zero).
    pub cmd_at_rest: AtomicBool,
    /// `cmd_x` and `cmd_at_rest` hold a command (set once, after the loop's first cycle).
    pub cmd_valid: AtomicBool,
    // --- path job: written by the job thread ---
    /// Id of the job being planned (0 = none planning).
    pub job_planning_id: AtomicU64,
    /// Job requests received.
    pub job_requests: AtomicU64,
    /// Job requests refused (any result ≠ 0).
    pub job_refused: AtomicU64,
    /// Job-request log lines held back by the job thread's rate limit.
    pub job_log_suppressed: AtomicU64,
    // --- heartbeats of the threads other than the loop (each written by its own thread;
    // the loop's is `heartbeat`), read by the supervisor (`crate::supervise`) ---
    /// +1 per pass of the publisher thread (at least every 20 ms).
    pub publisher_beat: AtomicU64,
    /// +1 per pass of the telemetry thread (at least every 10 ms).
    pub telemetry_beat: AtomicU64,
    /// +1 per pass of the job thread (every 1 ms while idle, after each request).
    pub job_beat: AtomicU64,
    /// CLOCK_MONOTONIC ns when the job thread took the request it is answering (0 = none):
    /// planning blocks it for up to the planning bound, which the supervisor allows.
    pub job_busy_since_ns: AtomicU64,
}

impl Counters {
    /// Assemble a status record (reader side; the caller sets `sequence`).
    pub fn snapshot(&self, timestamp_ns: u64) -> DaemonStatus {
        let w = self.wakeup.percentiles();
        let c = self.compute.percentiles();
        let h = self.handoff.percentiles();
        let l = |a: &AtomicU64| a.load(Relaxed);
        DaemonStatus {
            abi_version: ABI_VERSION,
            state: self.state.load(Relaxed),
            rt_flags: self.rt_flags.load(Relaxed),
            controller_status: self.controller_status.load(Relaxed),
            sequence: 0,
            timestamp_ns,
            period_ns: l(&self.period_ns),
            cycles: l(&self.cycles),
            steps: l(&self.steps),
            commands_published: l(&self.commands_published),
            skipped_periods: l(&self.skipped_periods),
            command_drops: l(&self.command_drops),
            publish_errors: l(&self.publish_errors),
            overruns_wakeup: l(&self.overruns_wakeup),
            overruns_compute: l(&self.overruns_compute),
            catch_up_cycles: l(&self.catch_up_cycles),
            setpoints_accepted: l(&self.setpoints_accepted),
            rejected_abi: l(&self.rejected_abi),
            rejected_sequence: l(&self.rejected_sequence),
            rejected_mode: l(&self.rejected_mode),
            rejected_non_finite: l(&self.rejected_non_finite),
            setpoints_superseded: l(&self.setpoints_superseded),
            receive_errors: l(&self.receive_errors),
            stale_events: l(&self.stale_events),
            log_drops: l(&self.log_drops),
            last_setpoint_sequence: l(&self.last_setpoint_sequence),
            last_command_sequence: l(&self.last_command_sequence),
            wakeup_p50_ns: w.p50,
            wakeup_p99_ns: w.p99,
            wakeup_max_ns: w.max,
            compute_p50_ns: c.p50,
            compute_p99_ns: c.p99,
            compute_max_ns: c.max,
            handoff_p50_ns: h.p50,
            handoff_p99_ns: h.p99,
            handoff_max_ns: h.max,
            rejected_publisher: l(&self.rejected_publisher),
            deadline_misses: l(&self.deadline_misses),
            stream_id: l(&self.stream_id),
            stream_ends: l(&self.stream_ends),
            job_id: 0,
            job_state: 0,
            job_result: 0,
            job_s: 0.0,
            job_remaining_s: 0.0,
            job_feed: 0.0,
        }
        .with_job(self)
    }
}

/// The job fields of a status record.
trait WithJob {
    fn with_job(self, c: &Counters) -> Self;
}

impl WithJob for DaemonStatus {
    /// The job fields: the job being planned while no job moves the robot, else the loop's job.
    fn with_job(mut self, c: &Counters) -> Self {
        let f = |a: &AtomicU64| f64::from_bits(a.load(Relaxed));
        let state = c.job_state.load(Relaxed);
        let planning = c.job_planning_id.load(Relaxed);
        let active = motiongen_ipc::JobState::from_u32(state).is_some_and(|s| s.is_active());
        if planning != 0 && !active {
            self.job_id = planning;
            self.job_state = motiongen_ipc::JobState::Planning as u32;
        } else {
            self.job_id = c.job_id.load(Relaxed);
            self.job_state = state;
            self.job_result = c.job_result.load(Relaxed);
            self.job_s = f(&c.job_s);
            self.job_remaining_s = f(&c.job_remaining_s);
            self.job_feed = f(&c.job_feed);
        }
        self
    }
}
