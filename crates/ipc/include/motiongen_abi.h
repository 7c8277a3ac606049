/* motiongen shared-memory ABI — GENERATED from crates/ipc (motiongen_ipc::cheader::render);
 * do not edit: `MOTIONGEN_BLESS=1 cargo test -p motiongen-ipc --test abi` rewrites it.
 * Transport, services and rules: docs/ABI.md. SI units; little-endian; no padding. */
#ifndef MOTIONGEN_ABI_H
#define MOTIONGEN_ABI_H

#include <stddef.h>
#include <stdint.h>

#if defined(__cplusplus)
#define MOTIONGEN_STATIC_ASSERT(c, m) static_assert(c, m)
#define MOTIONGEN_ALIGNOF(t) alignof(t)
extern "C" {
#else
#define MOTIONGEN_STATIC_ASSERT(c, m) _Static_assert(c, m)
#define MOTIONGEN_ALIGNOF(t) _Alignof(t)
#endif

#define MOTIONGEN_ABI_VERSION 6u
#define MOTIONGEN_ABI_ATTRIBUTE_KEY "motiongen.abi_version"
#define MOTIONGEN_MAX_JOINTS 36
#define MOTIONGEN_N_ACTUATED_MAX 6
#define MOTIONGEN_N_TASK 5
#define MOTIONGEN_N_POSE 6
#define MOTIONGEN_NAME_BYTES 16
#define MOTIONGEN_MAX_JOB_WAYPOINTS 64
#define MOTIONGEN_MAX_JOB_SEGMENTS 63
#define MOTIONGEN_MAX_JOB_SAMPLES 200000
#define MOTIONGEN_MAX_JOB_PLANNING_MS 60000

/* Service suffixes: "{prefix}/<suffix>". */
#define MOTIONGEN_SERVICE_SETPOINT "setpoint"
#define MOTIONGEN_SERVICE_COMMAND "command"
#define MOTIONGEN_SERVICE_STATUS "status"
#define MOTIONGEN_SERVICE_ROBOT_INFO "robot_info"
#define MOTIONGEN_SERVICE_JOB "job"
#define MOTIONGEN_SERVICE_JOB_REPLY "job_reply"

#define MOTIONGEN_MODE_TRACK 1u
#define MOTIONGEN_MODE_TARGET 2u
#define MOTIONGEN_MODE_HOLD 3u
#define MOTIONGEN_MODE_STOP 4u

#define MOTIONGEN_FLAG_END_OF_STREAM 1u

#define MOTIONGEN_STATE_STARTING 1u
#define MOTIONGEN_STATE_IDLE 2u
#define MOTIONGEN_STATE_TRACKING 3u
#define MOTIONGEN_STATE_STALE 4u
#define MOTIONGEN_STATE_SHUTTING_DOWN 5u
#define MOTIONGEN_STATE_STOPPED 6u
#define MOTIONGEN_STATE_JOB 7u
#define MOTIONGEN_STATE_WAITING_FOR_ROBOT 8u

#define MOTIONGEN_JOB_REQUEST_SUBMIT 1u
#define MOTIONGEN_JOB_REQUEST_START 2u
#define MOTIONGEN_JOB_REQUEST_FEED 3u
#define MOTIONGEN_JOB_REQUEST_PAUSE 4u
#define MOTIONGEN_JOB_REQUEST_RESUME 5u
#define MOTIONGEN_JOB_REQUEST_ABORT 6u

#define MOTIONGEN_JOB_STATE_NONE 0u
#define MOTIONGEN_JOB_STATE_PLANNING 1u
#define MOTIONGEN_JOB_STATE_READY 2u
#define MOTIONGEN_JOB_STATE_APPROACHING 3u
#define MOTIONGEN_JOB_STATE_RUNNING 4u
#define MOTIONGEN_JOB_STATE_PAUSING 5u
#define MOTIONGEN_JOB_STATE_PAUSED 6u
#define MOTIONGEN_JOB_STATE_DONE 7u
#define MOTIONGEN_JOB_STATE_ABORTED 8u
#define MOTIONGEN_JOB_STATE_FAILED 9u

#define MOTIONGEN_JOB_FLAG_FIXED_START_PHI_Z 1u
#define MOTIONGEN_JOB_FLAG_PHI_Z_HINTS 2u

#define MOTIONGEN_ROBOT_HEXAPOD_6UPS 1u
#define MOTIONGEN_ROBOT_SERIAL_6R 2u

#define MOTIONGEN_JOINT_REVOLUTE 1u
#define MOTIONGEN_JOINT_PRISMATIC 2u
#define MOTIONGEN_JOINT_BALL 3u

#define MOTIONGEN_LIMIT_POSITION 1u
#define MOTIONGEN_LIMIT_VELOCITY 2u
#define MOTIONGEN_LIMIT_ACCELERATION 4u
#define MOTIONGEN_LIMIT_LIMIT_POTENTIAL 8u
#define MOTIONGEN_LIMIT_TASK_CLIPPED 16u

/* Status codes (JointCommand.status, DaemonStatus.controller_status). */
#define MOTIONGEN_STATUS_OK 0u /**< everything nominal */
#define MOTIONGEN_STATUS_REJECT_NON_FINITE 1u /**< setpoint not finite (the loop drops these before the controller: counted in rejected_non_finite) */
#define MOTIONGEN_STATUS_REJECT_GIMBAL_LOCK 2u /**< phi_y within the gimbal-lock margin of +-90 deg */
#define MOTIONGEN_STATUS_REJECT_KINEMATICS 3u /**< the kinematics fail at the setpoint */
#define MOTIONGEN_STATUS_REJECT_WORKSPACE 4u /**< outside the workspace: no phi_z puts every joint inside its position limits */
#define MOTIONGEN_STATUS_REJECT_WORKSPACE_PHI_Z 5u /**< a joint position limit is violated at the current phi_z (another phi_z would do, not reachable within a sample) */
#define MOTIONGEN_STATUS_REJECT_STOPPING_POINT 6u /**< braking from the setpoint at the task deceleration would leave the joint position limits */
#define MOTIONGEN_STATUS_REJECT_STREAM_START 7u /**< the first sample of a track stream does not continue the commanded task (pose within the jump tolerance, velocity within one sample): approach with target first */
#define MOTIONGEN_STATUS_REJECT_JOB_ACTIVE 8u /**< a path job runs: track, target and hold setpoints are refused (stop aborts the job); ABI 5 */
#define MOTIONGEN_STATUS_REJECT_JUMP 10u /**< a track sample jumps: position beyond the jump tolerance, velocity or acceleration beyond the task limits */
#define MOTIONGEN_STATUS_REJECT_UNSAFE 11u /**< the controller's output would leave a joint limit: discarded, controlled stop */
#define MOTIONGEN_STATUS_DRIFT_CORRECTED 12u /**< the controller state did not match the last command and was corrected from it */
#define MOTIONGEN_STATUS_STOPPING 20u /**< controlled stop in progress (task decelerating along its motion) */
#define MOTIONGEN_STATUS_HOLDING 21u /**< task at rest (phi_z may still move until the nullspace motion settles) */
#define MOTIONGEN_STATUS_RETIRED_22 22u /**< retired (was FROZEN); never sent */
#define MOTIONGEN_STATUS_BRAKE_BEYOND_LIMITS 23u /**< the next sample of the last command's verified brake failed its re-check (not possible while every published command is safe; never seen): sent anyway and counted */
#define MOTIONGEN_STATUS_TARGET_REACHED 24u /**< the target is reached: task pose = goal exactly, at rest (phi_z may still settle); replaces 21 while a reached target is held */
#define MOTIONGEN_STATUS_DEGRADED_SINGULAR 30u /**< near a type-II singularity: outputs finite and inside the limits, quality degraded */
#define MOTIONGEN_STATUS_SLOWED 31u /**< a target approach runs below the configured task velocity (the joints could not follow it) */
#define MOTIONGEN_STATUS_BLENDING 32u /**< on_jump = blend: a jumped track sample is approached with the jerk-limited generator */
#define MOTIONGEN_STATUS_TRACK_PARTIAL 33u /**< a track sample not reachable within the joint limits this sample: the command moved part of the way */
#define MOTIONGEN_STATUS_WAITING_NO_JOINT_STATE 40u /**< state waiting-for-robot (status only, no command yet): no joint-state sample received */
#define MOTIONGEN_STATUS_WAITING_INVALID_JOINT_STATE 41u /**< state waiting-for-robot: the joint-state samples are not valid (abi_version, n_actuated, not finite, outside the position limits) */
#define MOTIONGEN_STATUS_WAITING_ROBOT_MOVING 42u /**< state waiting-for-robot: the measured actuators still move (not at rest, see "Drive side") */

/* Job result codes (JobReply.result, DaemonStatus.job_result). */
#define MOTIONGEN_JOB_OK 0u /**< accepted / done */
#define MOTIONGEN_JOB_BAD_ABI 1u /**< abi_version is not this daemon's */
#define MOTIONGEN_JOB_UNKNOWN_KIND 2u /**< unknown request kind */
#define MOTIONGEN_JOB_BAD_ID 3u /**< job_id is 0 */
#define MOTIONGEN_JOB_WAYPOINT_COUNT 4u /**< fewer than 2 or more than 64 waypoints */
#define MOTIONGEN_JOB_NON_FINITE 5u /**< a waypoint, limit or start phi_z is NaN or infinite */
#define MOTIONGEN_JOB_BAD_LIMITS 6u /**< a velocity limit, acceleration or jerk time <= 0, or above the daemon's task limits */
#define MOTIONGEN_JOB_UNREACHABLE 7u /**< a waypoint outside the workspace (or gimbal lock), or the fixed start phi_z infeasible there */
#define MOTIONGEN_JOB_NO_PLAN 8u /**< no plan inside every joint limit was found */
#define MOTIONGEN_JOB_BUSY 9u /**< another job is planning or moving the robot */
#define MOTIONGEN_JOB_UNKNOWN_JOB 10u /**< no accepted job with this job_id */
#define MOTIONGEN_JOB_STREAM_ACTIVE 11u /**< a setpoint stream is live: end or stop it first */
#define MOTIONGEN_JOB_BAD_FEED 12u /**< feed not finite or outside 0..1 */
#define MOTIONGEN_JOB_WRONG_STATE 13u /**< the request does not fit the job's state (start twice, resume a running job, ...) */
#define MOTIONGEN_JOB_BAD_FLAGS 14u /**< unknown flags bits */
#define MOTIONGEN_JOB_FOLLOW_FAILED 15u /**< the motion layer could not follow the plan: controlled stop (job_result of a failed job) */
#define MOTIONGEN_JOB_SHUTTING_DOWN 16u /**< the daemon is shutting down */
#define MOTIONGEN_JOB_NOT_SUPPORTED 17u /**< this daemon serves no path jobs */
#define MOTIONGEN_JOB_TOO_LONG 18u /**< the path needs more than MAX_JOB_SAMPLES (200000) plan samples at the loop period: refused before planning */
#define MOTIONGEN_JOB_PLAN_TIMEOUT 19u /**< planning took longer than the daemon's bound ([jobs] max_planning_time_ms, at most MAX_JOB_PLANNING_MS = 60000) */
#define MOTIONGEN_JOB_DAEMON_RESTARTED 20u /**< client-side verdict, never sent: the daemon restarted while the job was active (status sequence or cycles went back, or job_id 0): the job failed, it is never resumed */

/** iceoryx2 type name "motiongen.TaskSetpoint", 152 bytes, alignment 8. */
typedef struct motiongen_TaskSetpoint {
    uint32_t abi_version; /**< must equal ABI_VERSION (6) [-] */
    uint32_t mode; /**< 1 track, 2 target, 3 hold, 4 stop [enum] */
    uint64_t sequence; /**< strictly increasing per stream, never 0 [count] */
    uint64_t timestamp_ns; /**< client send time, CLOCK_MONOTONIC (informational) [ns] */
    double y[5]; /**< task pose (r_x, r_y, r_z, phi_x, phi_y), Cardan XYZ [m, m, m, rad, rad] */
    double yd[5]; /**< task velocity (time derivative of y) [m/s, rad/s] */
    double ydd[5]; /**< task acceleration [m/s^2, rad/s^2] */
    uint32_t flags; /**< 1 end of stream (last track sample); other bits 0 (ABI 4) [bits] */
    uint32_t reserved; /**< must be 0 (ABI 4) [-] */
} motiongen_TaskSetpoint;
MOTIONGEN_STATIC_ASSERT(sizeof(motiongen_TaskSetpoint) == 152, "motiongen_TaskSetpoint size");
MOTIONGEN_STATIC_ASSERT(MOTIONGEN_ALIGNOF(motiongen_TaskSetpoint) == 8, "motiongen_TaskSetpoint alignment");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_TaskSetpoint, abi_version) == 0, "motiongen_TaskSetpoint.abi_version offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_TaskSetpoint, mode) == 4, "motiongen_TaskSetpoint.mode offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_TaskSetpoint, sequence) == 8, "motiongen_TaskSetpoint.sequence offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_TaskSetpoint, timestamp_ns) == 16, "motiongen_TaskSetpoint.timestamp_ns offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_TaskSetpoint, y) == 24, "motiongen_TaskSetpoint.y offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_TaskSetpoint, yd) == 64, "motiongen_TaskSetpoint.yd offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_TaskSetpoint, ydd) == 104, "motiongen_TaskSetpoint.ydd offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_TaskSetpoint, flags) == 144, "motiongen_TaskSetpoint.flags offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_TaskSetpoint, reserved) == 148, "motiongen_TaskSetpoint.reserved offset");
#define MOTIONGEN_TYPE_NAME_TASKSETPOINT "motiongen.TaskSetpoint"

/** iceoryx2 type name "motiongen.JointCommand", 1144 bytes, alignment 8. */
typedef struct motiongen_JointCommand {
    uint32_t abi_version; /**< equals ABI_VERSION (6) [-] */
    uint32_t status; /**< controller status/fault code of this step, 0 = ok [code] */
    uint64_t sequence; /**< +1 per command produced; a gap = a dropped command [count] */
    uint64_t cycle; /**< period index the command was computed in [count] */
    uint64_t setpoint_sequence; /**< sequence of the newest accepted setpoint, 0 = none [count] */
    uint64_t timestamp_ns; /**< release time of the period, CLOCK_MONOTONIC [ns] */
    uint32_t daemon_state; /**< DaemonState: 1 starting, 2 idle, 3 tracking, 4 stale, 5 shutting-down, 6 stopped, 7 job (ABI 5), 8 waiting-for-robot (status only) [enum] */
    uint32_t n_joints; /**< valid entries in q, qd, qdd [count] */
    uint32_t n_actuated; /**< valid entries in theta, thetad, thetadd [count] */
    uint32_t active_limits; /**< 1 position, 2 velocity, 4 acceleration, 8 limit potential, 16 task clipped [bits] */
    uint32_t compute_ns; /**< wake-up to end of the controller step [ns] */
    uint32_t wakeup_ns; /**< wake-up latency of this period (saturated) [ns] */
    double q[36]; /**< all joint positions (first n_joints valid) [rad or m] */
    double qd[36]; /**< all joint velocities [rad/s or m/s] */
    double qdd[36]; /**< all joint accelerations [rad/s^2 or m/s^2] */
    double theta[6]; /**< actuated joint positions (first n_actuated valid) [rad or m] */
    double thetad[6]; /**< actuated joint velocities [rad/s or m/s] */
    double thetadd[6]; /**< actuated joint accelerations [rad/s^2 or m/s^2] */
    double x[6]; /**< full pose (r_x, r_y, r_z, phi_x, phi_y, phi_z) incl. the chosen phi_z [m, m, m, rad, rad, rad] */
    double h; /**< criterion: condition number of the manipulator Jacobian [1] */
    uint64_t stream_id; /**< stream setpoint_sequence belongs to: +1 per new stream accepted, 0 = none (ABI 4) [count] */
    uint64_t played_sequence; /**< sequence of the track sample this command plays, 0 = none (ABI 4) [count] */
} motiongen_JointCommand;
MOTIONGEN_STATIC_ASSERT(sizeof(motiongen_JointCommand) == 1144, "motiongen_JointCommand size");
MOTIONGEN_STATIC_ASSERT(MOTIONGEN_ALIGNOF(motiongen_JointCommand) == 8, "motiongen_JointCommand alignment");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, abi_version) == 0, "motiongen_JointCommand.abi_version offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, status) == 4, "motiongen_JointCommand.status offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, sequence) == 8, "motiongen_JointCommand.sequence offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, cycle) == 16, "motiongen_JointCommand.cycle offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, setpoint_sequence) == 24, "motiongen_JointCommand.setpoint_sequence offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, timestamp_ns) == 32, "motiongen_JointCommand.timestamp_ns offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, daemon_state) == 40, "motiongen_JointCommand.daemon_state offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, n_joints) == 44, "motiongen_JointCommand.n_joints offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, n_actuated) == 48, "motiongen_JointCommand.n_actuated offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, active_limits) == 52, "motiongen_JointCommand.active_limits offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, compute_ns) == 56, "motiongen_JointCommand.compute_ns offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, wakeup_ns) == 60, "motiongen_JointCommand.wakeup_ns offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, q) == 64, "motiongen_JointCommand.q offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, qd) == 352, "motiongen_JointCommand.qd offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, qdd) == 640, "motiongen_JointCommand.qdd offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, theta) == 928, "motiongen_JointCommand.theta offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, thetad) == 976, "motiongen_JointCommand.thetad offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, thetadd) == 1024, "motiongen_JointCommand.thetadd offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, x) == 1072, "motiongen_JointCommand.x offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, h) == 1120, "motiongen_JointCommand.h offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, stream_id) == 1128, "motiongen_JointCommand.stream_id offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JointCommand, played_sequence) == 1136, "motiongen_JointCommand.played_sequence offset");
#define MOTIONGEN_TYPE_NAME_JOINTCOMMAND "motiongen.JointCommand"

/** iceoryx2 type name "motiongen.DaemonStatus", 344 bytes, alignment 8. */
typedef struct motiongen_DaemonStatus {
    uint32_t abi_version; /**< equals ABI_VERSION (6) [-] */
    uint32_t state; /**< DaemonState (see JointCommand.daemon_state) [enum] */
    uint32_t rt_flags; /**< granted: 1 SCHED_FIFO, 2 CPU affinity, 4 mlockall [bits] */
    uint32_t controller_status; /**< status code of the most recent step [code] */
    uint64_t sequence; /**< +1 per status message [count] */
    uint64_t timestamp_ns; /**< assembly time, CLOCK_MONOTONIC [ns] */
    uint64_t period_ns; /**< loop period [ns] */
    uint64_t cycles; /**< periods elapsed (executed or skipped) [count] */
    uint64_t steps; /**< controller steps executed = commands produced [count] */
    uint64_t commands_published; /**< commands sent [count] */
    uint64_t skipped_periods; /**< periods not executed (loop fell behind) [count] */
    uint64_t command_drops; /**< commands dropped: hand-off queue full [count] */
    uint64_t publish_errors; /**< commands the publisher failed to loan/send [count] */
    uint64_t overruns_wakeup; /**< step ended after its deadline, cause: late wake-up [count] */
    uint64_t overruns_compute; /**< step ended after its deadline, cause: compute [count] */
    uint64_t catch_up_cycles; /**< periods executed late back-to-back (catch-up policy) [count] */
    uint64_t setpoints_accepted; /**< setpoints accepted [count] */
    uint64_t rejected_abi; /**< setpoints ignored: wrong abi_version [count] */
    uint64_t rejected_sequence; /**< setpoints ignored: sequence not increasing [count] */
    uint64_t rejected_mode; /**< setpoints ignored: unknown mode [count] */
    uint64_t rejected_non_finite; /**< setpoints ignored: NaN/inf in y, yd, ydd [count] */
    uint64_t setpoints_superseded; /**< valid setpoints replaced by a newer one in the same cycle [count] */
    uint64_t receive_errors; /**< setpoint subscriber errors [count] */
    uint64_t stale_events; /**< times the stream went stale (timeout) [count] */
    uint64_t log_drops; /**< log events dropped: log queue full [count] */
    uint64_t last_setpoint_sequence; /**< sequence of the last accepted setpoint [count] */
    uint64_t last_command_sequence; /**< sequence of the last command produced [count] */
    uint64_t wakeup_p50_ns; /**< wake-up latency, median [ns] */
    uint64_t wakeup_p99_ns; /**< wake-up latency, 99th percentile [ns] */
    uint64_t wakeup_max_ns; /**< wake-up latency, maximum [ns] */
    uint64_t compute_p50_ns; /**< compute time, median [ns] */
    uint64_t compute_p99_ns; /**< compute time, 99th percentile [ns] */
    uint64_t compute_max_ns; /**< compute time, maximum [ns] */
    uint64_t handoff_p50_ns; /**< loop enqueue to command sent, median [ns] */
    uint64_t handoff_p99_ns; /**< loop enqueue to command sent, 99th percentile [ns] */
    uint64_t handoff_max_ns; /**< loop enqueue to command sent, maximum [ns] */
    uint64_t rejected_publisher; /**< setpoints ignored: another publisher than the live stream's (ABI 2) [count] */
    uint64_t deadline_misses; /**< periods late (overruns_wakeup + overruns_compute) + periods skipped (ABI 3) [count] */
    uint64_t stream_id; /**< id of the newest stream accepted, 0 = none (ABI 4) [count] */
    uint64_t stream_ends; /**< track streams ended by their end-of-stream flag (ABI 4) [count] */
    uint64_t job_id; /**< id of the newest path job submitted, 0 = none (ABI 5) [count] */
    uint32_t job_state; /**< JobState: 0 none, 1 planning, 2 ready, 3 approaching, 4 running, 5 pausing, 6 paused, 7 done, 8 aborted, 9 failed (ABI 5) [enum] */
    uint32_t job_result; /**< 0, or the job result code it was refused or failed with (ABI 5) [code] */
    double job_s; /**< path parameter of the command: waypoint index + fraction of the segment, -1..0 on a planned approach from the robot's pose (ABI 5) [1] */
    double job_remaining_s; /**< planned time left on the path / feed; +inf while paused (ABI 5) [s] */
    double job_feed; /**< feed override in effect, 0..1 (ABI 5) [1] */
} motiongen_DaemonStatus;
MOTIONGEN_STATIC_ASSERT(sizeof(motiongen_DaemonStatus) == 344, "motiongen_DaemonStatus size");
MOTIONGEN_STATIC_ASSERT(MOTIONGEN_ALIGNOF(motiongen_DaemonStatus) == 8, "motiongen_DaemonStatus alignment");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, abi_version) == 0, "motiongen_DaemonStatus.abi_version offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, state) == 4, "motiongen_DaemonStatus.state offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, rt_flags) == 8, "motiongen_DaemonStatus.rt_flags offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, controller_status) == 12, "motiongen_DaemonStatus.controller_status offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, sequence) == 16, "motiongen_DaemonStatus.sequence offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, timestamp_ns) == 24, "motiongen_DaemonStatus.timestamp_ns offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, period_ns) == 32, "motiongen_DaemonStatus.period_ns offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, cycles) == 40, "motiongen_DaemonStatus.cycles offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, steps) == 48, "motiongen_DaemonStatus.steps offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, commands_published) == 56, "motiongen_DaemonStatus.commands_published offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, skipped_periods) == 64, "motiongen_DaemonStatus.skipped_periods offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, command_drops) == 72, "motiongen_DaemonStatus.command_drops offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, publish_errors) == 80, "motiongen_DaemonStatus.publish_errors offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, overruns_wakeup) == 88, "motiongen_DaemonStatus.overruns_wakeup offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, overruns_compute) == 96, "motiongen_DaemonStatus.overruns_compute offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, catch_up_cycles) == 104, "motiongen_DaemonStatus.catch_up_cycles offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, setpoints_accepted) == 112, "motiongen_DaemonStatus.setpoints_accepted offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, rejected_abi) == 120, "motiongen_DaemonStatus.rejected_abi offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, rejected_sequence) == 128, "motiongen_DaemonStatus.rejected_sequence offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, rejected_mode) == 136, "motiongen_DaemonStatus.rejected_mode offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, rejected_non_finite) == 144, "motiongen_DaemonStatus.rejected_non_finite offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, setpoints_superseded) == 152, "motiongen_DaemonStatus.setpoints_superseded offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, receive_errors) == 160, "motiongen_DaemonStatus.receive_errors offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, stale_events) == 168, "motiongen_DaemonStatus.stale_events offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, log_drops) == 176, "motiongen_DaemonStatus.log_drops offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, last_setpoint_sequence) == 184, "motiongen_DaemonStatus.last_setpoint_sequence offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, last_command_sequence) == 192, "motiongen_DaemonStatus.last_command_sequence offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, wakeup_p50_ns) == 200, "motiongen_DaemonStatus.wakeup_p50_ns offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, wakeup_p99_ns) == 208, "motiongen_DaemonStatus.wakeup_p99_ns offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, wakeup_max_ns) == 216, "motiongen_DaemonStatus.wakeup_max_ns offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, compute_p50_ns) == 224, "motiongen_DaemonStatus.compute_p50_ns offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, compute_p99_ns) == 232, "motiongen_DaemonStatus.compute_p99_ns offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, compute_max_ns) == 240, "motiongen_DaemonStatus.compute_max_ns offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, handoff_p50_ns) == 248, "motiongen_DaemonStatus.handoff_p50_ns offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, handoff_p99_ns) == 256, "motiongen_DaemonStatus.handoff_p99_ns offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, handoff_max_ns) == 264, "motiongen_DaemonStatus.handoff_max_ns offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, rejected_publisher) == 272, "motiongen_DaemonStatus.rejected_publisher offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, deadline_misses) == 280, "motiongen_DaemonStatus.deadline_misses offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, stream_id) == 288, "motiongen_DaemonStatus.stream_id offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, stream_ends) == 296, "motiongen_DaemonStatus.stream_ends offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, job_id) == 304, "motiongen_DaemonStatus.job_id offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, job_state) == 312, "motiongen_DaemonStatus.job_state offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, job_result) == 316, "motiongen_DaemonStatus.job_result offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, job_s) == 320, "motiongen_DaemonStatus.job_s offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, job_remaining_s) == 328, "motiongen_DaemonStatus.job_remaining_s offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_DaemonStatus, job_feed) == 336, "motiongen_DaemonStatus.job_feed offset");
#define MOTIONGEN_TYPE_NAME_DAEMONSTATUS "motiongen.DaemonStatus"

/** iceoryx2 type name "motiongen.RobotInfo", 2152 bytes, alignment 8. */
typedef struct motiongen_RobotInfo {
    uint32_t abi_version; /**< equals ABI_VERSION (6) [-] */
    uint32_t kind; /**< RobotKind: 1 hexapod 6-UPS (36 joints), 2 serial 6R (6 joints) [enum] */
    uint32_t n_joints; /**< valid entries of the per-joint arrays (= JointCommand.n_joints) [count] */
    uint32_t n_actuated; /**< valid entries of actuated_index (= JointCommand.n_actuated) [count] */
    uint64_t sequence; /**< +1 per published change, 1 = first [count] */
    uint64_t robot_file_hash; /**< FNV-1a 64 of the robot file's bytes [-] */
    uint64_t period_ns; /**< loop period = sample time of a track stream [ns] */
    uint32_t actuated_index[6]; /**< theta[i] = q[actuated_index[i]] [index] */
    uint32_t joint_kind[36]; /**< per joint: 1 revolute (rad), 2 prismatic (m), 3 ball-joint angle (rad) [enum] */
    double q_min[36]; /**< lower position limit per joint (-inf = none) [rad or m] */
    double q_max[36]; /**< upper position limit per joint (+inf = none) [rad or m] */
    double qd_max[36]; /**< velocity limit per joint [rad/s or m/s] */
    double qdd_max[36]; /**< acceleration limit per joint [rad/s^2 or m/s^2] */
    double task_v_max[5]; /**< task velocity limit per task axis (r_x, r_y, r_z, phi_x, phi_y) [m/s, rad/s] */
    double task_a_max[5]; /**< task acceleration limit per task axis [m/s^2, rad/s^2] */
    double jump_tolerance[5]; /**< largest |y - y_predicted| of a track sample before it is a jump [m, rad] */
    char robot_name[64]; /**< robot name, NUL-padded [UTF-8] */
    char daemon_version[32]; /**< daemon version, NUL-padded [UTF-8] */
    char joint_names[36][16]; /**< joint names in q order, NUL-padded [UTF-8] */
} motiongen_RobotInfo;
MOTIONGEN_STATIC_ASSERT(sizeof(motiongen_RobotInfo) == 2152, "motiongen_RobotInfo size");
MOTIONGEN_STATIC_ASSERT(MOTIONGEN_ALIGNOF(motiongen_RobotInfo) == 8, "motiongen_RobotInfo alignment");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_RobotInfo, abi_version) == 0, "motiongen_RobotInfo.abi_version offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_RobotInfo, kind) == 4, "motiongen_RobotInfo.kind offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_RobotInfo, n_joints) == 8, "motiongen_RobotInfo.n_joints offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_RobotInfo, n_actuated) == 12, "motiongen_RobotInfo.n_actuated offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_RobotInfo, sequence) == 16, "motiongen_RobotInfo.sequence offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_RobotInfo, robot_file_hash) == 24, "motiongen_RobotInfo.robot_file_hash offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_RobotInfo, period_ns) == 32, "motiongen_RobotInfo.period_ns offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_RobotInfo, actuated_index) == 40, "motiongen_RobotInfo.actuated_index offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_RobotInfo, joint_kind) == 64, "motiongen_RobotInfo.joint_kind offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_RobotInfo, q_min) == 208, "motiongen_RobotInfo.q_min offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_RobotInfo, q_max) == 496, "motiongen_RobotInfo.q_max offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_RobotInfo, qd_max) == 784, "motiongen_RobotInfo.qd_max offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_RobotInfo, qdd_max) == 1072, "motiongen_RobotInfo.qdd_max offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_RobotInfo, task_v_max) == 1360, "motiongen_RobotInfo.task_v_max offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_RobotInfo, task_a_max) == 1400, "motiongen_RobotInfo.task_a_max offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_RobotInfo, jump_tolerance) == 1440, "motiongen_RobotInfo.jump_tolerance offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_RobotInfo, robot_name) == 1480, "motiongen_RobotInfo.robot_name offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_RobotInfo, daemon_version) == 1544, "motiongen_RobotInfo.daemon_version offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_RobotInfo, joint_names) == 1576, "motiongen_RobotInfo.joint_names offset");
#define MOTIONGEN_TYPE_NAME_ROBOTINFO "motiongen.RobotInfo"

/** iceoryx2 type name "motiongen.JobRequest", 3152 bytes, alignment 8. */
typedef struct motiongen_JobRequest {
    uint32_t abi_version; /**< must equal ABI_VERSION (6) [-] */
    uint32_t kind; /**< JobRequestKind: 1 submit, 2 start, 3 feed, 4 pause, 5 resume, 6 abort [enum] */
    uint64_t request_id; /**< client's number of the request, echoed in the reply [count] */
    uint64_t job_id; /**< the job (chosen by the client at submit), never 0 [count] */
    uint32_t n_waypoints; /**< valid waypoints, 2..=64 (submit) [count] */
    uint32_t flags; /**< 1 start_phi_z fixes the first pose's phi_z, 2 phi_z_hints valid (submit); other bits 0 [bits] */
    double v_max_m_s; /**< path velocity limit, position axes (submit) [m/s] */
    double v_max_rad_s; /**< path velocity limit, angle axes (submit) [rad/s] */
    double t_acc_s; /**< acceleration time: a_max = v_max / t_acc (submit) [s] */
    double t_jerk_s; /**< jerk time: j_max = a_max / t_jerk (submit) [s] */
    double start_phi_z; /**< phi_z at the first waypoint if flags bit 1 (submit) [rad] */
    double feed; /**< feed override 0..1 (feed) [1] */
    double waypoints[320]; /**< waypoint k = (r_x, r_y, r_z, phi_x, phi_y) at [5k, 5k+5) (submit) [m, m, m, rad, rad] */
    double phi_z_hints[64]; /**< phi_z per waypoint, segment timing only, if flags bit 2 (submit) [rad] */
} motiongen_JobRequest;
MOTIONGEN_STATIC_ASSERT(sizeof(motiongen_JobRequest) == 3152, "motiongen_JobRequest size");
MOTIONGEN_STATIC_ASSERT(MOTIONGEN_ALIGNOF(motiongen_JobRequest) == 8, "motiongen_JobRequest alignment");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobRequest, abi_version) == 0, "motiongen_JobRequest.abi_version offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobRequest, kind) == 4, "motiongen_JobRequest.kind offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobRequest, request_id) == 8, "motiongen_JobRequest.request_id offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobRequest, job_id) == 16, "motiongen_JobRequest.job_id offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobRequest, n_waypoints) == 24, "motiongen_JobRequest.n_waypoints offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobRequest, flags) == 28, "motiongen_JobRequest.flags offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobRequest, v_max_m_s) == 32, "motiongen_JobRequest.v_max_m_s offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobRequest, v_max_rad_s) == 40, "motiongen_JobRequest.v_max_rad_s offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobRequest, t_acc_s) == 48, "motiongen_JobRequest.t_acc_s offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobRequest, t_jerk_s) == 56, "motiongen_JobRequest.t_jerk_s offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobRequest, start_phi_z) == 64, "motiongen_JobRequest.start_phi_z offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobRequest, feed) == 72, "motiongen_JobRequest.feed offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobRequest, waypoints) == 80, "motiongen_JobRequest.waypoints offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobRequest, phi_z_hints) == 2640, "motiongen_JobRequest.phi_z_hints offset");
#define MOTIONGEN_TYPE_NAME_JOBREQUEST "motiongen.JobRequest"

/** iceoryx2 type name "motiongen.JobReply", 560 bytes, alignment 8. */
typedef struct motiongen_JobReply {
    uint32_t abi_version; /**< equals ABI_VERSION (6) [-] */
    uint32_t kind; /**< the request kind answered [enum] */
    uint64_t request_id; /**< request_id of the request answered [count] */
    uint64_t job_id; /**< job_id of the request answered [count] */
    uint32_t result; /**< 0 accepted / done, else a job result code [code] */
    uint32_t n_segments; /**< valid entries of max_cond_per_segment (submit) [count] */
    double planned_duration_s; /**< path duration at feed 1, approach excluded (submit) [s] */
    double predicted_max_cond; /**< predicted max cond(J_x^-1) on the path (submit) [1] */
    double planning_time_s; /**< time the planner took (submit) [s] */
    double max_cond_per_segment[63]; /**< predicted max cond per segment s in [k, k+1] (submit) [1] */
} motiongen_JobReply;
MOTIONGEN_STATIC_ASSERT(sizeof(motiongen_JobReply) == 560, "motiongen_JobReply size");
MOTIONGEN_STATIC_ASSERT(MOTIONGEN_ALIGNOF(motiongen_JobReply) == 8, "motiongen_JobReply alignment");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobReply, abi_version) == 0, "motiongen_JobReply.abi_version offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobReply, kind) == 4, "motiongen_JobReply.kind offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobReply, request_id) == 8, "motiongen_JobReply.request_id offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobReply, job_id) == 16, "motiongen_JobReply.job_id offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobReply, result) == 24, "motiongen_JobReply.result offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobReply, n_segments) == 28, "motiongen_JobReply.n_segments offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobReply, planned_duration_s) == 32, "motiongen_JobReply.planned_duration_s offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobReply, predicted_max_cond) == 40, "motiongen_JobReply.predicted_max_cond offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobReply, planning_time_s) == 48, "motiongen_JobReply.planning_time_s offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_JobReply, max_cond_per_segment) == 56, "motiongen_JobReply.max_cond_per_segment offset");
#define MOTIONGEN_TYPE_NAME_JOBREPLY "motiongen.JobReply"

/** iceoryx2 type name "motiongen.ActuatorState", 72 bytes, alignment 8. */
typedef struct motiongen_ActuatorState {
    uint32_t abi_version; /**< must equal ABI_VERSION (6) [-] */
    uint32_t n_actuated; /**< valid entries in theta; must be 6 (the hexapod's legs) [count] */
    uint64_t sequence; /**< +1 per sample (informational) [count] */
    uint64_t timestamp_ns; /**< measurement time, publisher's CLOCK_MONOTONIC (informational) [ns] */
    double theta[6]; /**< measured actuator positions (leg lengths), legs in robot-file order [m] */
} motiongen_ActuatorState;
MOTIONGEN_STATIC_ASSERT(sizeof(motiongen_ActuatorState) == 72, "motiongen_ActuatorState size");
MOTIONGEN_STATIC_ASSERT(MOTIONGEN_ALIGNOF(motiongen_ActuatorState) == 8, "motiongen_ActuatorState alignment");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_ActuatorState, abi_version) == 0, "motiongen_ActuatorState.abi_version offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_ActuatorState, n_actuated) == 4, "motiongen_ActuatorState.n_actuated offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_ActuatorState, sequence) == 8, "motiongen_ActuatorState.sequence offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_ActuatorState, timestamp_ns) == 16, "motiongen_ActuatorState.timestamp_ns offset");
MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_ActuatorState, theta) == 24, "motiongen_ActuatorState.theta offset");
#define MOTIONGEN_TYPE_NAME_ACTUATORSTATE "motiongen.ActuatorState"

#if defined(__cplusplus)
}
#endif

#endif /* MOTIONGEN_ABI_H */
