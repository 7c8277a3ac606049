//! The job thread: path-job requests from `{prefix}/job`, planning, the hand-off of plans to the
//! loop, and one answer per request on `{prefix}/job_reply` (ABI 5, `docs/ABI.md` "Path jobs").
//!
//! **Cold code, never on the loop thread.** It allocates, blocks for as long as a plan takes
//! (seconds), sleeps and does I/O. It talks to the loop only through two bounded lock-free
//! queues in [`crate::Shared`]: one [`JobAction`] per request goes in (the loop takes at most one
//! per period and hands it to [`crate::CycleController::job`]), the loop's [`JobAnswer`] comes
//! back. Plans are allocated here and dropped here: a plan the controller gives back (replaced,
//! refused) returns in the answer.
//!
//! What a request is checked for here (before any planning): `abi_version`, `kind`,
//! `job_id` ≠ 0, and for a submit `flags` and 2 ≤ `n_waypoints` ≤ 64, no other job planning or
//! moving the robot; a feed must be finite in 0..=1. The path itself (finite values, limits,
//! reachability) is the [`JobPlanner`]'s to check. Everything that depends on the robot's state
//! (a live stream, start twice, pause a finished job) is answered by the loop and the
//! controller.
//!
//! **On record, bounded** ([`serve`]): every submit is one `job submitted` line when it
//! arrives and one `job accepted` / `job refused` line (result code and name) when it is
//! answered; every other request one line with its result. The lines pass a token bucket
//! ([`LOG_BURST`] at once, [`LOG_PER_S`] per second): a client's normal traffic is logged
//! line by line, a flood (10 kHz of requests) costs a few lines per second, each carrying the
//! number held back since the previous one (`suppressed`), and a summary line once the flood
//! has passed; the totals are in the counters (`job_requests`, `job_refused`,
//! `job_log_suppressed`) and in the `daemon stopped` line.

use crate::controller::{JobAction, JobAnswer, PlanBox};
use crate::daemon::Shared;
use core::sync::atomic::Ordering::{Acquire, Relaxed};
use iceoryx2::prelude::*;
use motiongen_ipc::codes::{
    JOB_BAD_ABI, JOB_BAD_FEED, JOB_BAD_FLAGS, JOB_BAD_ID, JOB_BUSY, JOB_NOT_SUPPORTED,
    JOB_SHUTTING_DOWN, JOB_UNKNOWN_KIND, JOB_WAYPOINT_COUNT,
};
use motiongen_ipc::{
    JobFlags, JobReply, JobRequest, JobRequestKind, JobState, ABI_VERSION, MAX_JOB_WAYPOINTS,
};
use std::time::{Duration, Instant};

/// How long the job thread waits for the loop to take and answer one action.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(2);
/// Poll period of the job thread (requests, answers, stop).
const POLL: Duration = Duration::from_millis(1);

/// A finished plan and the accepted answer that describes it.
pub struct Planned {
    /// The plan, handed to the controller as it is.
    pub plan: PlanBox,
    /// The reply to send once the loop holds the plan (`result` 0, figures filled).
    pub reply: JobReply,
}

/// What the robot is doing when a job is submitted (from the loop's last command).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JobContext {
    /// Commanded pose x (r m, φx, φy, φz rad).
    pub x: [f64; 6],
    /// Commanded actuated joints θ (an arm: its joints q, the branch it is on), rad or m.
    pub theta: [f64; 6],
    /// The command is at rest (every joint velocity and acceleration zero).
    pub at_rest: bool,
}

/// Turns a submitted path into a plan. Runs on the job thread only (may allocate and take
/// seconds); the daemon serves no jobs without one.
pub trait JobPlanner: Send + 'static {
    /// Plan `request`, a submit whose header, flags and waypoint count are checked, for a
    /// robot at `now`. `Err` is a `codes::JOB_*` reason.
    fn plan(&mut self, request: &JobRequest, now: &JobContext) -> Result<Planned, u32>;
}

/// The checks of the module docs that need no planner and no loop: `Err` is the refusal.
pub fn precheck(req: &JobRequest) -> Result<JobRequestKind, u32> {
    if req.abi_version != ABI_VERSION {
        return Err(JOB_BAD_ABI);
    }
    let kind = JobRequestKind::from_u32(req.kind).ok_or(JOB_UNKNOWN_KIND)?;
    if req.job_id == 0 {
        return Err(JOB_BAD_ID);
    }
    match kind {
        JobRequestKind::Submit => {
            if req.flags & !JobFlags::ALL != 0 {
                return Err(JOB_BAD_FLAGS);
            }
            if !(2..=MAX_JOB_WAYPOINTS as u32).contains(&req.n_waypoints) {
                return Err(JOB_WAYPOINT_COUNT);
            }
        }
        JobRequestKind::Feed if !(req.feed.is_finite() && (0.0..=1.0).contains(&req.feed)) => {
            return Err(JOB_BAD_FEED);
        }
        _ => {}
    }
    Ok(kind)
}

/// The action a checked request asks of the loop (a submit's comes from its plan).
fn action_of(kind: JobRequestKind, req: &JobRequest) -> Option<JobAction> {
    let job_id = req.job_id;
    Some(match kind {
        JobRequestKind::Submit => return None,
        JobRequestKind::Start => JobAction::Start { job_id },
        JobRequestKind::Feed => JobAction::Feed {
            job_id,
            feed: req.feed,
        },
        JobRequestKind::Pause => JobAction::Pause { job_id },
        JobRequestKind::Resume => JobAction::Resume { job_id },
        JobRequestKind::Abort => JobAction::Abort { job_id },
    })
}

/// The job side of the loop hand-off (see the module docs).
pub struct JobDesk<'a> {
    shared: &'a Shared,
    planner: Option<Box<dyn JobPlanner>>,
    token: u64,
}

impl<'a> JobDesk<'a> {
    /// A desk over `shared`'s queues; without a planner every submit is refused
    /// ([`JOB_NOT_SUPPORTED`]).
    pub fn new(shared: &'a Shared, planner: Option<Box<dyn JobPlanner>>) -> Self {
        Self {
            shared,
            planner,
            token: 0,
        }
    }

    fn shutting_down(&self) -> bool {
        self.shared.stop.load(Relaxed) || self.shared.counters.loop_done.load(Acquire)
    }

    /// Hand `action` to the loop and wait for its answer.
    fn ask_loop(&mut self, action: JobAction) -> JobAnswer {
        self.token += 1;
        let token = self.token;
        if let Err((_, action)) = self.shared.jobs_in.push((token, action)) {
            // Never happens (one request at a time); a plan in it is dropped here.
            drop(action);
            return JobAnswer {
                result: JOB_BUSY,
                retired: None,
            };
        }
        let t0 = Instant::now();
        loop {
            while let Some((t, answer)) = self.shared.jobs_out.pop() {
                if t == token {
                    return answer;
                }
                // A late answer to an earlier, timed-out action: drop its plan here.
            }
            if self.shared.counters.loop_done.load(Acquire) || t0.elapsed() > ANSWER_TIMEOUT {
                return JobAnswer {
                    result: JOB_SHUTTING_DOWN,
                    retired: None,
                };
            }
            std::thread::sleep(POLL);
        }
    }

    /// Answer one request (blocking for as long as its plan takes). A request that reached the
    /// planner or the loop is answered only after a status record taken after its effect was
    /// published ([`crate::telemetry::StatusBarrier`]; docs/ABI.md "Replies and the status
    /// record").
    pub fn handle(&mut self, req: &JobRequest) -> JobReply {
        let (reply, settled) = self.answer(req);
        if settled {
            self.await_status();
        }
        reply
    }

    /// Wait until the telemetry thread has published a status record taken after now (bounded:
    /// a telemetry thread that does not answer within [`ANSWER_TIMEOUT`] is a dead one, which
    /// the supervisor sees by itself).
    fn await_status(&self) {
        let barrier = &self.shared.status_barrier;
        let ticket = barrier.request();
        let t0 = Instant::now();
        while !barrier.served(ticket) {
            if self.shared.telemetry_stop.load(Acquire) || t0.elapsed() > ANSWER_TIMEOUT {
                tracing::warn!("no status record published before a job reply");
                return;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }

    /// The reply, and whether the request reached the planner or the loop (so the status
    /// record may have changed because of it).
    fn answer(&mut self, req: &JobRequest) -> (JobReply, bool) {
        let kind = match precheck(req) {
            Ok(k) => k,
            Err(code) => return (JobReply::to(req, code), false),
        };
        if self.shutting_down() {
            return (JobReply::to(req, JOB_SHUTTING_DOWN), false);
        }
        if let Some(action) = action_of(kind, req) {
            let answer = self.ask_loop(action);
            return (JobReply::to(req, answer.result), true);
        }
        // Submit.
        let c = &self.shared.counters;
        let state = JobState::from_u32(c.job_state.load(Relaxed)).unwrap_or(JobState::None);
        if state.is_active() {
            return (JobReply::to(req, JOB_BUSY), false);
        }
        if self.planner.is_none() {
            return (JobReply::to(req, JOB_NOT_SUPPORTED), false);
        }
        // A submit that arrives before the loop's first command (a client that connected as the
        // daemon started) waits for it: the pose to plan from is not known before.
        // A daemon still waiting for the robot's measured state (no loop yet) counts the
        // timeout from the loop's start.
        let mut t0 = Instant::now();
        while !c.cmd_valid.load(Acquire) {
            if c.state.load(Relaxed) == motiongen_ipc::DaemonState::WaitingForRobot as u32 {
                t0 = Instant::now();
            }
            if self.shutting_down() || t0.elapsed() > ANSWER_TIMEOUT {
                return (JobReply::to(req, JOB_SHUTTING_DOWN), false);
            }
            std::thread::sleep(POLL);
        }
        let Some(planner) = self.planner.as_mut() else {
            return (JobReply::to(req, JOB_NOT_SUPPORTED), false);
        };
        c.job_planning_id.store(req.job_id, Relaxed);
        let now = JobContext {
            x: core::array::from_fn(|i| f64::from_bits(c.cmd_x[i].load(Relaxed))),
            theta: core::array::from_fn(|i| f64::from_bits(c.cmd_theta[i].load(Relaxed))),
            at_rest: c.cmd_at_rest.load(Relaxed),
        };
        let planned = planner.plan(req, &now);
        c.job_planning_id.store(0, Relaxed);
        let reply = match planned {
            Err(code) => JobReply::to(req, code),
            Ok(p) => {
                let answer = self.ask_loop(JobAction::Load {
                    job_id: req.job_id,
                    plan: p.plan,
                });
                if answer.result == 0 {
                    let mut reply = p.reply;
                    reply.abi_version = ABI_VERSION;
                    reply.kind = req.kind;
                    reply.request_id = req.request_id;
                    reply.job_id = req.job_id;
                    reply.result = 0;
                    reply
                } else {
                    JobReply::to(req, answer.result)
                }
            }
        };
        // The status said `planning` meanwhile: the reply comes after a record that no longer
        // does.
        (reply, true)
    }

    /// Drop answers nobody waits for (and the plans in them).
    pub fn collect(&mut self) {
        while self.shared.jobs_out.pop().is_some() {}
    }
}

/// Nice value of the job thread (and of the planner's worker threads, which inherit it):
/// planning never competes with the loop or the publisher for a core on equal terms.
pub const JOB_THREAD_NICE: i32 = 10;

/// Lower the calling thread's scheduling priority to [`JOB_THREAD_NICE`] (best effort).
pub(crate) fn lower_priority() {
    // SAFETY: setpriority on the calling thread's own tid; no memory is passed.
    let r = unsafe {
        libc::setpriority(
            libc::PRIO_PROCESS as _,
            libc::gettid() as _,
            JOB_THREAD_NICE,
        )
    };
    if r != 0 {
        tracing::warn!("job thread: setpriority failed; planning runs at normal priority");
    }
}

/// Job-request log lines let through at once (module docs).
pub const LOG_BURST: u32 = 20;
/// Job-request log lines per second beyond the burst.
pub const LOG_PER_S: f64 = 5.0;

/// The request kind's name in log lines.
fn kind_name(kind: u32) -> &'static str {
    match JobRequestKind::from_u32(kind) {
        Some(JobRequestKind::Submit) => "submit",
        Some(JobRequestKind::Start) => "start",
        Some(JobRequestKind::Feed) => "feed",
        Some(JobRequestKind::Pause) => "pause",
        Some(JobRequestKind::Resume) => "resume",
        Some(JobRequestKind::Abort) => "abort",
        None => "unknown",
    }
}

/// The job thread's log lines (module docs): rate-limited, counted.
struct RequestLog {
    bucket: crate::events::TokenBucket,
    last_line_ns: u64,
}

impl RequestLog {
    fn new() -> Self {
        Self {
            bucket: crate::events::TokenBucket::new(LOG_BURST, LOG_PER_S),
            last_line_ns: 0,
        }
    }

    /// Let one line through `line(suppressed)` if the bucket allows, else count it.
    fn line(&mut self, c: &crate::counters::Counters, now_ns: u64, line: impl FnOnce(u64)) {
        match self.bucket.allow(now_ns) {
            Some(suppressed) => {
                self.last_line_ns = now_ns;
                line(suppressed);
            }
            None => crate::counters::bump(&c.job_log_suppressed),
        }
    }

    /// Once a second without a line: report the lines held back since the last one.
    fn flush(&mut self, c: &crate::counters::Counters, now_ns: u64) {
        if self.bucket.pending() > 0 && now_ns.saturating_sub(self.last_line_ns) >= 1_000_000_000 {
            self.last_line_ns = now_ns;
            tracing::warn!(
                suppressed = self.bucket.take_pending(),
                job_requests = c.job_requests.load(Relaxed),
                job_refused = c.job_refused.load(Relaxed),
                "job request lines held back by the rate limit"
            );
        }
    }

    /// The lines of one answered request.
    fn answered(
        &mut self,
        c: &crate::counters::Counters,
        now_ns: u64,
        req: &JobRequest,
        reply: &JobReply,
    ) {
        let kind = kind_name(req.kind);
        let (job_id, request_id, result) = (req.job_id, req.request_id, reply.result);
        let result_name = motiongen_ipc::codes::job_name(result);
        self.line(c, now_ns, |suppressed| {
            if result != 0 {
                tracing::warn!(
                    job_id,
                    request_id,
                    kind,
                    result,
                    result_name,
                    suppressed,
                    "job refused"
                );
            } else if req.kind == JobRequestKind::Submit as u32 {
                tracing::info!(
                    job_id,
                    request_id,
                    kind,
                    result,
                    result_name,
                    planned_duration_s = reply.planned_duration_s,
                    predicted_max_cond = reply.predicted_max_cond,
                    planning_time_s = reply.planning_time_s,
                    suppressed,
                    "job accepted"
                );
            } else {
                tracing::info!(
                    job_id,
                    request_id,
                    kind,
                    result,
                    result_name,
                    suppressed,
                    "job request accepted"
                );
            }
        });
    }
}

/// The job thread's body: serve `{prefix}/job` until the daemon stops. One `job_beat` per
/// pass; `job_busy_since_ns` set while a request is answered (the supervisor's heartbeat
/// rule, [`crate::supervise`]).
pub(crate) fn serve(
    desk: &mut JobDesk<'_>,
    subscriber: &iceoryx2::port::subscriber::Subscriber<ipc::Service, JobRequest, ()>,
    publisher: &iceoryx2::port::publisher::Publisher<ipc::Service, JobReply, ()>,
) {
    use crate::clock::monotonic_ns;
    use crate::counters::bump;
    lower_priority();
    let c = &desk.shared.counters;
    let mut log = RequestLog::new();
    while !desk.shared.telemetry_stop.load(Acquire) {
        #[cfg(feature = "fault-injection")]
        if crate::fault::hit(crate::ThreadKind::Jobs, monotonic_ns()) {
            return;
        }
        bump(&c.job_beat);
        let mut idle = true;
        loop {
            match subscriber.receive() {
                Ok(Some(sample)) => {
                    idle = false;
                    let req = *sample.payload();
                    drop(sample);
                    let t_ns = monotonic_ns();
                    bump(&c.job_requests);
                    if req.kind == JobRequestKind::Submit as u32 {
                        log.line(c, t_ns, |suppressed| {
                            tracing::info!(
                                job_id = req.job_id,
                                request_id = req.request_id,
                                n_waypoints = req.n_waypoints,
                                v_max_m_s = req.v_max_m_s,
                                v_max_rad_s = req.v_max_rad_s,
                                suppressed,
                                "job submitted"
                            )
                        });
                    }
                    c.job_busy_since_ns.store(t_ns.max(1), Relaxed);
                    let reply = desk.handle(&req);
                    c.job_busy_since_ns.store(0, Relaxed);
                    bump(&c.job_beat);
                    if reply.result != 0 {
                        bump(&c.job_refused);
                    }
                    if publisher.send_copy(reply).is_err() {
                        tracing::warn!(job_id = req.job_id, "job reply publish failed");
                    }
                    log.answered(c, monotonic_ns(), &req, &reply);
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(error = ?e, "job request receive failed");
                    break;
                }
            }
        }
        desk.collect();
        log.flush(c, monotonic_ns());
        if idle {
            std::thread::sleep(POLL);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::sync::atomic::Ordering::Release;
    use std::sync::{Arc, Mutex};

    /// Records the robot state it was asked to plan from; refuses every job (no hand-off).
    struct Recorder(Arc<Mutex<Option<JobContext>>>);

    impl JobPlanner for Recorder {
        fn plan(&mut self, _: &JobRequest, now: &JobContext) -> Result<Planned, u32> {
            *self.0.lock().unwrap() = Some(*now);
            Err(motiongen_ipc::codes::JOB_NO_PLAN)
        }
    }

    fn submit() -> JobRequest {
        let mut r = JobRequest::new(JobRequestKind::Submit, 1, 7);
        r.n_waypoints = 2;
        r
    }

    /// Seen in `motiongen bench deadline --plan`: a submit right after the daemon started was
    /// planned from the counters' zero pose (unreachable) before the loop's first command.
    #[test]
    fn a_submit_before_the_loops_first_command_waits_for_the_pose() {
        let shared = Shared::new(&crate::DaemonConfig::default().loop_);
        let seen = Arc::new(Mutex::new(None));
        std::thread::scope(|s| {
            s.spawn(|| {
                std::thread::sleep(Duration::from_millis(30));
                let c = &shared.counters;
                for (i, v) in [-0.05, 0.04, 0.7, 0.785, 0.0, 0.5].iter().enumerate() {
                    c.cmd_x[i].store(f64::to_bits(*v), Relaxed);
                    c.cmd_theta[i].store(f64::to_bits(0.6 + 0.01 * i as f64), Relaxed);
                }
                c.cmd_at_rest.store(true, Relaxed);
                c.cmd_valid.store(true, Release);
            });
            let mut desk = JobDesk::new(&shared, Some(Box::new(Recorder(seen.clone()))));
            let reply = desk.handle(&submit());
            assert_eq!(reply.result, motiongen_ipc::codes::JOB_NO_PLAN);
        });
        let now = seen.lock().unwrap().expect("the planner was called");
        assert_eq!(now.x, [-0.05, 0.04, 0.7, 0.785, 0.0, 0.5]);
        assert_eq!(now.theta, [0.6, 0.61, 0.62, 0.63, 0.64, 0.65]);
        assert!(now.at_rest);
    }

    /// A loop that never produces a command (it died at start): the submit is answered, not
    /// planned from nothing.
    #[test]
    fn a_submit_without_any_command_is_refused_after_the_answer_timeout() {
        let shared = Shared::new(&crate::DaemonConfig::default().loop_);
        let seen = Arc::new(Mutex::new(None));
        let mut desk = JobDesk::new(&shared, Some(Box::new(Recorder(seen.clone()))));
        let reply = desk.handle(&submit());
        assert_eq!(reply.result, JOB_SHUTTING_DOWN);
        assert!(seen.lock().unwrap().is_none());
    }
}
