"""Python client of the motiongen daemon over iceoryx2 shared memory.

Uses PyPI's ``iceoryx2`` package, the version matching the Rust crate the daemon is built with
(``iceoryx2==0.10.0`` for motiongen's iceoryx2 0.10), and ``ctypes`` structures that mirror
``docs/ABI.md`` field by field (offsets, sizes and iceoryx2 type names are asserted at import and
compared with the Rust layout by ``tests/e2e_python.rs``).

    from motiongen_client import Client, TaskSetpoint, MODE_TRACK

    client = Client.connect("motiongen/hexapod", wait_s=5.0)  # checks the ABI version first
    client.send(MODE_TRACK, seq, y, yd, ydd)                  # SI units, sequence strictly increasing
    for cmd in client.receive_commands():                     # JointCommand copies, oldest first
        print(cmd.sequence, cmd.x[5], cmd.h)
    status = client.latest_status()                           # DaemonStatus or None

``python motiongen_client.py layout`` prints the structures' layout as JSON (needs no iceoryx2).

Not real-time (Python); fine for streaming at 1 kHz on an idle core, not for a hard deadline.
Run it as the same user as the daemon (shared-memory permissions, docs/systemd.md).
"""

import ctypes
import json
import math
import sys
import time
from typing import Callable, Iterable, List, Optional, Sequence, Tuple

Vec5 = Sequence[float]

try:
    import iceoryx2 as iox2
except ImportError as _e:  # the layout part works without it
    iox2 = None
    _IMPORT_ERROR = _e

ABI_VERSION = 6
ABI_ATTRIBUTE_KEY = "motiongen.abi_version"
IOX2_VERSION = "0.10.0"

MAX_JOINTS = 36
N_ACTUATED_MAX = 6
N_TASK = 5
N_POSE = 6
NAME_BYTES = 16

FLAG_END_OF_STREAM = 1

ROBOT_HEXAPOD_6UPS, ROBOT_SERIAL_6R = 1, 2
JOINT_REVOLUTE, JOINT_PRISMATIC, JOINT_BALL = 1, 2, 3

# Status codes (docs/ABI.md "Status codes"; the ones a client acts on).
STATUS_OK, STATUS_REJECT_STREAM_START, STATUS_REJECT_JUMP = 0, 7, 10
STATUS_STOPPING, STATUS_HOLDING, STATUS_TARGET_REACHED = 20, 21, 24

MODE_TRACK, MODE_TARGET, MODE_HOLD, MODE_STOP = 1, 2, 3, 4
MODE_NAMES = {1: "track", 2: "target", 3: "hold", 4: "stop"}

STATE_STARTING, STATE_IDLE, STATE_TRACKING, STATE_STALE, STATE_SHUTTING_DOWN, STATE_STOPPED = (
    1, 2, 3, 4, 5, 6)
STATE_JOB = 7
# Status only, before the loop starts: waiting for the robot's measured state at rest
# (controller_status = the reason, 40..42).
STATE_WAITING_FOR_ROBOT = 8
STATE_NAMES = {1: "starting", 2: "idle", 3: "tracking", 4: "stale", 5: "shutting-down",
               6: "stopped", 7: "job", 8: "waiting-for-robot"}

# Path jobs (ABI 5, docs/ABI.md "Path jobs").
MAX_JOB_WAYPOINTS = 64
MAX_JOB_SEGMENTS = MAX_JOB_WAYPOINTS - 1
JOB_SUBMIT, JOB_START, JOB_FEED, JOB_PAUSE, JOB_RESUME, JOB_ABORT = 1, 2, 3, 4, 5, 6
JOB_FLAG_FIXED_START_PHI_Z, JOB_FLAG_PHI_Z_HINTS = 1, 2
JOB_STATE_NAMES = {0: "none", 1: "planning", 2: "ready", 3: "approaching", 4: "running",
                   5: "pausing", 6: "paused", 7: "done", 8: "aborted", 9: "failed"}
JOB_STATES = {v: k for k, v in JOB_STATE_NAMES.items()}
# Job result codes (JobReply.result, DaemonStatus.job_result).
JOB_RESULTS = {0: "JOB_OK", 1: "JOB_BAD_ABI", 2: "JOB_UNKNOWN_KIND", 3: "JOB_BAD_ID",
               4: "JOB_WAYPOINT_COUNT", 5: "JOB_NON_FINITE", 6: "JOB_BAD_LIMITS",
               7: "JOB_UNREACHABLE", 8: "JOB_NO_PLAN", 9: "JOB_BUSY", 10: "JOB_UNKNOWN_JOB",
               11: "JOB_STREAM_ACTIVE", 12: "JOB_BAD_FEED", 13: "JOB_WRONG_STATE",
               14: "JOB_BAD_FLAGS", 15: "JOB_FOLLOW_FAILED", 16: "JOB_SHUTTING_DOWN",
               17: "JOB_NOT_SUPPORTED", 18: "JOB_TOO_LONG", 19: "JOB_PLAN_TIMEOUT",
               20: "JOB_DAEMON_RESTARTED"}
JOB_CODE = {v: k for k, v in JOB_RESULTS.items()}

_u32, _u64, _f64 = ctypes.c_uint32, ctypes.c_uint64, ctypes.c_double


class TaskSetpoint(ctypes.Structure):
    """Client -> daemon, service ``{prefix}/setpoint``; 152 bytes, alignment 8."""

    _fields_ = [
        ("abi_version", _u32),      # must equal ABI_VERSION
        ("mode", _u32),             # MODE_TRACK, MODE_TARGET, MODE_HOLD, MODE_STOP
        ("sequence", _u64),         # strictly increasing per stream, never 0
        ("timestamp_ns", _u64),     # client send time, CLOCK_MONOTONIC (informational)
        ("y", _f64 * N_TASK),       # m, m, m, rad, rad (r_x, r_y, r_z, phi_x, phi_y)
        ("yd", _f64 * N_TASK),      # m/s, rad/s
        ("ydd", _f64 * N_TASK),     # m/s^2, rad/s^2
        ("flags", _u32),            # FLAG_END_OF_STREAM on the last track sample (ABI 4)
        ("reserved", _u32),         # must be 0
    ]

    @staticmethod
    def type_name() -> str:
        return "motiongen.TaskSetpoint"


class JointCommand(ctypes.Structure):
    """Daemon -> clients, service ``{prefix}/command``, one per executed period; 1144 bytes."""

    _fields_ = [
        ("abi_version", _u32),
        ("status", _u32),             # controller status/fault code, 0 = ok
        ("sequence", _u64),           # +1 per command produced; a gap = a dropped command
        ("cycle", _u64),              # period index
        ("setpoint_sequence", _u64),  # newest accepted setpoint answered, 0 = none
        ("timestamp_ns", _u64),       # release time of the period, CLOCK_MONOTONIC
        ("daemon_state", _u32),       # STATE_*
        ("n_joints", _u32),
        ("n_actuated", _u32),
        ("active_limits", _u32),      # 1 position, 2 velocity, 4 acceleration, 8 potential, 16 task clipped
        ("compute_ns", _u32),
        ("wakeup_ns", _u32),
        ("q", _f64 * MAX_JOINTS),     # rad or m
        ("qd", _f64 * MAX_JOINTS),
        ("qdd", _f64 * MAX_JOINTS),
        ("theta", _f64 * N_ACTUATED_MAX),
        ("thetad", _f64 * N_ACTUATED_MAX),
        ("thetadd", _f64 * N_ACTUATED_MAX),
        ("x", _f64 * N_POSE),         # r_x, r_y, r_z, phi_x, phi_y, phi_z (m, rad)
        ("h", _f64),                  # condition number of the manipulator Jacobian
        ("stream_id", _u64),          # stream setpoint_sequence belongs to (+1 per new stream)
        ("played_sequence", _u64),    # track sample this command plays, 0 = none
    ]

    @staticmethod
    def type_name() -> str:
        return "motiongen.JointCommand"


_STATUS_COUNTERS = [
    "period_ns", "cycles", "steps", "commands_published", "skipped_periods", "command_drops",
    "publish_errors", "overruns_wakeup", "overruns_compute", "catch_up_cycles",
    "setpoints_accepted", "rejected_abi", "rejected_sequence", "rejected_mode",
    "rejected_non_finite", "setpoints_superseded", "receive_errors", "stale_events", "log_drops",
    "last_setpoint_sequence", "last_command_sequence", "wakeup_p50_ns", "wakeup_p99_ns",
    "wakeup_max_ns", "compute_p50_ns", "compute_p99_ns", "compute_max_ns", "handoff_p50_ns",
    "handoff_p99_ns", "handoff_max_ns", "rejected_publisher", "deadline_misses", "stream_id",
    "stream_ends",
]


class DaemonStatus(ctypes.Structure):
    """Daemon -> clients, service ``{prefix}/status`` (10 Hz default + a final one); 344 bytes."""

    _fields_ = [
        ("abi_version", _u32),
        ("state", _u32),
        ("rt_flags", _u32),           # 1 SCHED_FIFO, 2 CPU affinity, 4 mlockall
        ("controller_status", _u32),
        ("sequence", _u64),
        ("timestamp_ns", _u64),
    ] + [(n, _u64) for n in _STATUS_COUNTERS] + [
        ("job_id", _u64),             # newest path job submitted (ABI 5)
        ("job_state", _u32),          # JOB_STATE_NAMES
        ("job_result", _u32),         # JOB_RESULTS
        ("job_s", _f64),              # path parameter: waypoint index + segment fraction
        ("job_remaining_s", _f64),    # planned time left / feed (inf at feed 0)
        ("job_feed", _f64),           # feed in effect
    ]

    @staticmethod
    def type_name() -> str:
        return "motiongen.DaemonStatus"

    def as_dict(self) -> dict:
        return {n: getattr(self, n) for n, _ in self._fields_}


class RobotInfo(ctypes.Structure):
    """Daemon -> clients, service ``{prefix}/robot_info`` (start-up and on change); 2152 bytes.
    Joint order, kinds and every limit the daemon holds commands to (SI; +-inf = none)."""

    _fields_ = [
        ("abi_version", _u32),
        ("kind", _u32),               # ROBOT_HEXAPOD_6UPS, ROBOT_SERIAL_6R
        ("n_joints", _u32),
        ("n_actuated", _u32),
        ("sequence", _u64),           # +1 per published change
        ("robot_file_hash", _u64),    # FNV-1a 64 of the robot file
        ("period_ns", _u64),          # loop period = track sample time
        ("actuated_index", _u32 * N_ACTUATED_MAX),
        ("joint_kind", _u32 * MAX_JOINTS),
        ("q_min", _f64 * MAX_JOINTS),
        ("q_max", _f64 * MAX_JOINTS),
        ("qd_max", _f64 * MAX_JOINTS),
        ("qdd_max", _f64 * MAX_JOINTS),
        ("task_v_max", _f64 * N_TASK),
        ("task_a_max", _f64 * N_TASK),
        ("jump_tolerance", _f64 * N_TASK),
        ("robot_name", ctypes.c_char * 64),
        ("daemon_version", ctypes.c_char * 32),
        ("joint_names", (ctypes.c_char * NAME_BYTES) * MAX_JOINTS),
    ]

    @staticmethod
    def type_name() -> str:
        return "motiongen.RobotInfo"

    def names(self) -> list:
        """Joint names in ``q`` order."""
        return [bytes(self.joint_names[i]).split(b"\0")[0].decode() for i in range(self.n_joints)]

    def limits(self) -> dict:
        """``{"q_min", "q_max", "qd_max", "qdd_max", "joint_kind"}`` -> lists of MAX_JOINTS
        values (what :class:`CommandChecker` takes)."""
        return {k: list(getattr(self, k))
                for k in ("q_min", "q_max", "qd_max", "qdd_max", "joint_kind")}

    def as_dict(self) -> dict:
        n = self.n_joints
        return {
            "kind": self.kind, "n_joints": n, "n_actuated": self.n_actuated,
            "sequence": self.sequence, "robot_file_hash": self.robot_file_hash,
            "period_ns": self.period_ns, "robot_name": self.robot_name.decode(),
            "daemon_version": self.daemon_version.decode(), "joint_names": self.names(),
            "actuated_index": list(self.actuated_index)[:self.n_actuated],
            "joint_kind": list(self.joint_kind)[:n],
            **{k: v[:n] for k, v in self.limits().items()},
            "task_v_max": list(self.task_v_max), "task_a_max": list(self.task_a_max),
            "jump_tolerance": list(self.jump_tolerance),
        }


class JobRequest(ctypes.Structure):
    """Client -> daemon job thread, service ``{prefix}/job`` (ABI 5); 3152 bytes."""

    _fields_ = [
        ("abi_version", _u32),
        ("kind", _u32),               # JOB_SUBMIT ... JOB_ABORT
        ("request_id", _u64),         # echoed in the reply
        ("job_id", _u64),             # never 0
        ("n_waypoints", _u32),        # 2..=64 (submit)
        ("flags", _u32),              # JOB_FLAG_* (submit)
        ("v_max_m_s", _f64),
        ("v_max_rad_s", _f64),
        ("t_acc_s", _f64),
        ("t_jerk_s", _f64),
        ("start_phi_z", _f64),        # rad, with JOB_FLAG_FIXED_START_PHI_Z
        ("feed", _f64),               # 0..1 (feed)
        ("waypoints", _f64 * (5 * MAX_JOB_WAYPOINTS)),  # waypoint k at [5k, 5k+5), SI
        ("phi_z_hints", _f64 * MAX_JOB_WAYPOINTS),      # rad, with JOB_FLAG_PHI_Z_HINTS
    ]

    @staticmethod
    def type_name() -> str:
        return "motiongen.JobRequest"


class JobReply(ctypes.Structure):
    """Daemon job thread -> clients, service ``{prefix}/job_reply`` (ABI 5); 560 bytes."""

    _fields_ = [
        ("abi_version", _u32),
        ("kind", _u32),
        ("request_id", _u64),
        ("job_id", _u64),
        ("result", _u32),             # 0 accepted / done, else JOB_RESULTS
        ("n_segments", _u32),
        ("planned_duration_s", _f64),
        ("predicted_max_cond", _f64),
        ("planning_time_s", _f64),
        ("max_cond_per_segment", _f64 * MAX_JOB_SEGMENTS),
    ]

    @staticmethod
    def type_name() -> str:
        return "motiongen.JobReply"

    def as_dict(self) -> dict:
        return {
            "kind": self.kind, "request_id": self.request_id, "job_id": self.job_id,
            "result": self.result, "result_name": JOB_RESULTS.get(self.result, "?"),
            "planned_duration_s": self.planned_duration_s,
            "predicted_max_cond": self.predicted_max_cond,
            "planning_time_s": self.planning_time_s,
            "max_cond_per_segment": list(self.max_cond_per_segment)[:self.n_segments],
        }


MESSAGES = [(TaskSetpoint, 152), (JointCommand, 1144), (DaemonStatus, 344)]

for _t, _size in MESSAGES + [(RobotInfo, 2152), (JobRequest, 3152), (JobReply, 560)]:
    assert ctypes.sizeof(_t) == _size, (_t.__name__, ctypes.sizeof(_t))
    assert ctypes.alignment(_t) == 8, _t.__name__
    _end = 0
    for _n, _ft in _t._fields_:  # no implicit padding: every byte belongs to a field
        assert getattr(_t, _n).offset == _end, (_t.__name__, _n)
        _end += ctypes.sizeof(_ft)
    assert _end == _size, _t.__name__


JOB_MESSAGES = [(JobRequest, 3152), (JobReply, 560)]


def layout() -> list:
    """Name, iceoryx2 type name, size, alignment and (field, offset, size) of every message a
    client uses (the three stream messages, then the two path-job messages)."""
    return [{
        "name": t.__name__,
        "type_name": t.type_name(),
        "size": ctypes.sizeof(t),
        "align": ctypes.alignment(t),
        "fields": [[n, getattr(t, n).offset, getattr(t, n).size] for n, _ in t._fields_],
    } for t, _ in MESSAGES + JOB_MESSAGES]


def monotonic_ns() -> int:
    """CLOCK_MONOTONIC in ns, the clock of every ``*_ns`` field."""
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def setpoint(mode: int, sequence: int, y, yd=(0.0,) * 5, ydd=(0.0,) * 5,
             timestamp_ns: int = None, end_of_stream: bool = False) -> TaskSetpoint:
    """A setpoint with the current ABI version (``end_of_stream``: the last track sample)."""
    sp = TaskSetpoint()
    sp.abi_version = ABI_VERSION
    sp.mode = mode
    sp.flags = FLAG_END_OF_STREAM if end_of_stream else 0
    sp.sequence = sequence
    sp.timestamp_ns = monotonic_ns() if timestamp_ns is None else timestamp_ns
    for i in range(N_TASK):
        sp.y[i], sp.yd[i], sp.ydd[i] = y[i], yd[i], ydd[i]
    return sp


def sleep_until_ns(deadline_ns: int) -> None:
    """Sleep to an absolute CLOCK_MONOTONIC deadline (coarse sleep, then a short spin)."""
    while True:
        left = deadline_ns - monotonic_ns()
        if left <= 0:
            return
        if left > 300_000:
            time.sleep((left - 200_000) * 1e-9)


class ConnectError(Exception):
    """Connecting to the daemon failed."""


class NotRunning(ConnectError):
    """The service does not exist: no daemon serves this prefix."""


class AbiMismatch(ConnectError):
    """The service carries another (or no) motiongen ABI version than this client's."""

    def __init__(self, service: str, daemon_version):
        self.service, self.daemon_version = service, daemon_version
        if daemon_version is None:
            msg = f"service '{service}' carries no motiongen ABI version: not a motiongen daemon"
        else:
            msg = (f"ABI mismatch on service '{service}': the daemon speaks ABI version "
                   f"{daemon_version}, this client version {ABI_VERSION}; use matching versions")
        super().__init__(msg)


class TypeMismatch(ConnectError):
    """Same ABI version but another payload type name, size or alignment."""


class PortError(ConnectError):
    """A publisher/subscriber could not be created (too many clients connected?)."""


def _require_iox2():
    if iox2 is None:
        raise RuntimeError(
            f"the Python package iceoryx2 is not installed ({_IMPORT_ERROR}); "
            f"pip install iceoryx2=={IOX2_VERSION}")


class Client:
    """A connection to one daemon: a setpoint publisher, command and status subscribers."""

    def __init__(self, prefix: str):
        _require_iox2()
        iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
        self.prefix = prefix
        self._node = (iox2.NodeBuilder.new()
                      .name(iox2.NodeName.new("motiongen-py-client"))
                      .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
                      .create(iox2.ServiceType.Ipc))
        # A crashed client's ports hold publisher slots until its dead node is cleaned up.
        try:
            self._node.try_cleanup_dead_nodes()
        except Exception:  # another process is cleaning up: fine
            pass
        self._commands_service = self._open("command", JointCommand)
        self._setpoint_service = self._open("setpoint", TaskSetpoint)
        self._status_service = self._open("status", DaemonStatus)
        try:
            self._publisher = self._setpoint_service.publisher_builder().create()
        except Exception as e:
            raise PortError(f"cannot create a publisher on '{prefix}/setpoint' ({e}): "
                            "too many clients connected?") from e
        try:
            self._commands = (self._commands_service.subscriber_builder()
                              .buffer_size(256).create())
            self._status = self._status_service.subscriber_builder().buffer_size(4).create()
        except Exception as e:
            raise PortError(f"cannot create a subscriber under '{prefix}' ({e})") from e
        self._last_status = None
        self.foreign_abi_commands = 0

    @classmethod
    def connect(cls, prefix: str, wait_s: float = 0.0) -> "Client":
        """Connect; with ``wait_s`` > 0 retry while the daemon is not (yet) running."""
        t0 = time.monotonic()
        while True:
            try:
                c = cls(prefix)
                if c.daemon_present():
                    return c
                err = NotRunning(f"no daemon publishes on '{prefix}/command'")
            except NotRunning as e:
                err = e
            if time.monotonic() - t0 >= wait_s:
                raise err
            time.sleep(0.05)

    def _open(self, kind: str, t):
        name = f"{self.prefix}/{kind}"
        service_name = iox2.ServiceName.new(name)
        # 1. The ABI version attribute, before opening (a clearer error than IncompatibleTypes).
        details = iox2.Service.details(service_name, iox2.config.global_config(),
                                       iox2.MessagingPattern.PublishSubscribe,
                                       iox2.ServiceType.Ipc)
        if details is None:
            raise NotRunning(f"no motiongen daemon is serving '{self.prefix}' "
                             f"(service '{name}' does not exist)")
        key = iox2.AttributeKey.new(ABI_ATTRIBUTE_KEY)
        versions = [v.to_string() for v in details.attributes().key_values(key)]
        if versions != [str(ABI_VERSION)]:
            raise AbiMismatch(name, versions[0] if versions else None)
        # 2. Open, requiring the attribute; iceoryx2 checks type name, size and alignment.
        verifier = iox2.AttributeVerifier.new().require(
            key, iox2.AttributeValue.new(str(ABI_VERSION)))
        try:
            return (self._node.service_builder(service_name).publish_subscribe(t)
                    .open_with_attributes(verifier))
        except iox2.PublishSubscribeOpenError as e:
            what = str(e)
            if "DoesNotExist" in what:
                raise NotRunning(f"service '{name}' does not exist") from e
            if "IncompatibleTypes" in what:
                raise TypeMismatch(f"message type mismatch on '{name}': the daemon's payload is "
                                   f"not {t.type_name()} ({ctypes.sizeof(t)} bytes)") from e
            if "IncompatibleAttributes" in what:
                raise AbiMismatch(name, None) from e
            raise ConnectError(f"cannot open service '{name}': {what}") from e

    def daemon_present(self) -> bool:
        """Whether a daemon currently publishes commands."""
        return self._commands_service.dynamic_config.number_of_publishers > 0

    def send(self, mode: int, sequence: int, y, yd=(0.0,) * 5, ydd=(0.0,) * 5,
             end_of_stream: bool = False) -> None:
        """Send one setpoint (SI units; ``sequence`` strictly increasing, starting at 1;
        ``end_of_stream`` on the last sample of a track stream ends it without a stale stop)."""
        self._publisher.send_copy(setpoint(mode, sequence, y, yd, ydd,
                                           end_of_stream=end_of_stream))

    # Typed helpers, one per mode (docs/ABI.md "Modes"). Every helper sends exactly one setpoint
    # with the given ``sequence``: the sample number in periods (sequence = time, ABI.md
    # "Streams"), strictly increasing across all modes of one client.

    def track(self, sequence: int, y: Vec5, yd: Vec5 = (0.0,) * 5, ydd: Vec5 = (0.0,) * 5,
              end_of_stream: bool = False) -> None:
        """One sample of a track stream: task pose ``y`` (x, y, z m; A, B rad) with its rate and
        acceleration. The first sample must continue the task (status 7 otherwise); the last one
        carries ``end_of_stream=True``."""
        self.send(MODE_TRACK, sequence, y, yd, ydd, end_of_stream=end_of_stream)

    def target(self, sequence: int, goal: Vec5) -> None:
        """Drive to ``goal`` with the daemon's jerk-limited generator (status 24 once reached);
        re-send every period while the approach should go on."""
        self.send(MODE_TARGET, sequence, goal)

    def hold(self, sequence: int) -> None:
        """Controlled stop, then hold the pose (status 20, then 21)."""
        self.send(MODE_HOLD, sequence, (0.0,) * 5)

    def stop(self, sequence: int) -> None:
        """Controlled stop along the current motion (status 20, then 21)."""
        self.send(MODE_STOP, sequence, (0.0,) * 5)

    def approach(self, goal: Vec5, first_sequence: int, period_s: float = 1e-3,
                 timeout_s: float = 30.0, settle_periods: int = 5,
                 on_commands: Optional[Callable[[List["JointCommand"]], None]] = None
                 ) -> Tuple[int, bool]:
        """Send ``target(goal)`` once per period until the daemon answers status 24
        (``TARGET_REACHED``) with the pose at the goal for ``settle_periods`` answers in a row, or
        ``timeout_s`` passes. Returns (next sequence, reached). ``on_commands`` sees every
        received command batch (e.g. a ``CommandChecker``)."""
        seq = first_sequence
        period_ns = int(round(period_s * 1e9))
        t0 = time.monotonic()
        next_ns = monotonic_ns()
        in_a_row = 0
        while in_a_row <= settle_periods:
            self.target(seq, goal)
            seq += 1
            next_ns += period_ns
            sleep_until_ns(next_ns)
            cmds = self.receive_commands()
            if on_commands is not None and cmds:
                on_commands(cmds)
            if cmds:
                c = cmds[-1]
                d = max(abs(c.x[i] - goal[i]) for i in range(N_TASK))
                at = c.status == STATUS_TARGET_REACHED and d < 1e-9
                in_a_row = in_a_row + 1 if at else 0
            if time.monotonic() - t0 > timeout_s:
                return seq, False
        return seq, True

    def stream(self, samples: Iterable[Tuple[Vec5, Vec5, Vec5]], first_sequence: int,
               period_s: float = 1e-3,
               on_commands: Optional[Callable[[List["JointCommand"]], None]] = None) -> int:
        """Stream ``samples`` ((y, yd, ydd) per period) as one track stream at absolute
        deadlines, one sample per period, the last one flagged end of stream. The sequence
        advances by one per period; a late sender still numbers by time (ABI.md "Streams").
        Returns the next free sequence."""
        items = list(samples)
        period_ns = int(round(period_s * 1e9))
        t0 = monotonic_ns() + period_ns
        for k, (y, yd, ydd) in enumerate(items):
            sleep_until_ns(t0 + k * period_ns)
            self.track(first_sequence + k, y, yd, ydd, end_of_stream=k == len(items) - 1)
            cmds = self.receive_commands()
            if on_commands is not None and cmds:
                on_commands(cmds)
        return first_sequence + len(items)

    def robot_info(self, wait_s: float = 2.0) -> "RobotInfo":
        """The daemon's robot description (``{prefix}/robot_info``), waiting up to ``wait_s``."""
        service = self._open("robot_info", RobotInfo)
        sub = service.subscriber_builder().buffer_size(2).create()
        t0 = time.monotonic()
        try:
            while True:
                got = [r for r in self._take(sub, RobotInfo) if r.abi_version == ABI_VERSION]
                if got:
                    return got[-1]
                if time.monotonic() - t0 >= wait_s:
                    raise NotRunning(f"no robot info on '{self.prefix}/robot_info' "
                                     f"within {wait_s} s")
                time.sleep(0.005)
        finally:
            sub.delete()

    def send_setpoint(self, sp: TaskSetpoint) -> None:
        self._publisher.send_copy(sp)

    @staticmethod
    def _take(sub, t):
        out = []
        while True:
            sample = sub.receive()
            if sample is None:
                return out
            m = t()
            ctypes.memmove(ctypes.byref(m), sample.payload_ptr, ctypes.sizeof(t))
            sample.delete()  # at most 2 borrowed samples per subscriber
            out.append(m)

    def receive_commands(self) -> list:
        """Every command received since the last call (copies, oldest first). Commands with a
        foreign ``abi_version`` are dropped and counted in ``foreign_abi_commands``."""
        cmds = self._take(self._commands, JointCommand)
        good = [c for c in cmds if c.abi_version == ABI_VERSION]
        self.foreign_abi_commands += len(cmds) - len(good)
        return good

    def latest_command(self):
        cmds = self.receive_commands()
        return cmds[-1] if cmds else None

    def latest_status(self):
        """The newest status record received so far (kept across calls), None before one."""
        for s in self._take(self._status, DaemonStatus):
            if s.abi_version == ABI_VERSION:
                self._last_status = s
        return self._last_status

    def close(self) -> None:
        for attr in ("_publisher", "_commands", "_status"):
            port = getattr(self, attr, None)
            if port is not None:
                port.delete()
                setattr(self, attr, None)


class JobClient:
    """Path jobs of one daemon (docs/ABI.md "Path jobs"): requests on ``{prefix}/job``, one
    answer each on ``{prefix}/job_reply``. Uses a :class:`Client`'s node; not real-time."""

    def __init__(self, client: "Client"):
        self._client = client
        self._requests_service = client._open("job", JobRequest)
        self._replies_service = client._open("job_reply", JobReply)
        try:
            self._replies = self._replies_service.subscriber_builder().buffer_size(16).create()
            self._publisher = self._requests_service.publisher_builder().create()
        except Exception as e:
            raise PortError(f"cannot create the job ports under '{client.prefix}' ({e})") from e
        self._next = 1

    def request(self, req: JobRequest, timeout_s: float = 5.0) -> JobReply:
        """Send ``req`` (``request_id`` replaced by the next number) and wait for its answer.

        The daemon sends a reply only after a status record that shows its effect (docs/ABI.md
        "Replies and the status record"): ``Client.latest_status()`` called after this returns
        shows the job in the state the reply leads to, or a later one."""
        req.abi_version = req.abi_version or ABI_VERSION
        req.request_id = self._next
        self._next += 1
        Client._take(self._replies, JobReply)
        self._publisher.send_copy(req)
        t0 = time.monotonic()
        while True:
            for r in Client._take(self._replies, JobReply):
                if r.request_id == req.request_id and r.job_id == req.job_id:
                    return r
            if time.monotonic() - t0 > timeout_s:
                raise TimeoutError(f"no answer to job request {req.request_id} "
                                   f"(kind {req.kind}, job {req.job_id}) in {timeout_s} s")
            time.sleep(0.002)

    @staticmethod
    def submit_request(job_id: int, waypoints, v_max_m_s: float, v_max_rad_s: float,
                       t_acc_s: float, t_jerk_s: float, start_phi_z=None,
                       phi_z_hints=None) -> JobRequest:
        """The submit request of a path (waypoints (r_x, r_y, r_z m, phi_x, phi_y rad))."""
        r = JobRequest()
        r.abi_version, r.kind, r.job_id = ABI_VERSION, JOB_SUBMIT, job_id
        r.n_waypoints = len(waypoints)
        for k, w in enumerate(list(waypoints)[:MAX_JOB_WAYPOINTS]):
            for i in range(5):
                r.waypoints[5 * k + i] = float(w[i])
        r.v_max_m_s, r.v_max_rad_s, r.t_acc_s, r.t_jerk_s = v_max_m_s, v_max_rad_s, t_acc_s, t_jerk_s
        if start_phi_z is not None:
            r.flags |= JOB_FLAG_FIXED_START_PHI_Z
            r.start_phi_z = float(start_phi_z)
        if phi_z_hints is not None:
            r.flags |= JOB_FLAG_PHI_Z_HINTS
            for k, v in enumerate(list(phi_z_hints)[:MAX_JOB_WAYPOINTS]):
                r.phi_z_hints[k] = float(v)
        return r

    def submit(self, job_id: int, waypoints, v_max_m_s: float, v_max_rad_s: float,
               t_acc_s: float, t_jerk_s: float, start_phi_z=None, phi_z_hints=None,
               timeout_s: float = 60.0) -> JobReply:
        """Submit a path and wait for its plan (``result`` 0 = accepted, else a JOB_* code)."""
        return self.request(self.submit_request(job_id, waypoints, v_max_m_s, v_max_rad_s,
                                                t_acc_s, t_jerk_s, start_phi_z, phi_z_hints),
                            timeout_s)

    def _simple(self, kind: int, job_id: int, feed: float = 0.0,
                timeout_s: float = 5.0) -> JobReply:
        r = JobRequest()
        r.abi_version, r.kind, r.job_id, r.feed = ABI_VERSION, kind, job_id, feed
        return self.request(r, timeout_s)

    def start(self, job_id: int) -> JobReply:
        return self._simple(JOB_START, job_id)

    def feed(self, job_id: int, feed: float) -> JobReply:
        return self._simple(JOB_FEED, job_id, feed)

    def pause(self, job_id: int) -> JobReply:
        return self._simple(JOB_PAUSE, job_id)

    def resume(self, job_id: int) -> JobReply:
        return self._simple(JOB_RESUME, job_id)

    def abort(self, job_id: int) -> JobReply:
        return self._simple(JOB_ABORT, job_id)

    def close(self) -> None:
        for attr in ("_publisher", "_replies"):
            port = getattr(self, attr, None)
            if port is not None:
                port.delete()
                setattr(self, attr, None)



class JobWatch:
    """The owner's view of one job across status records, daemon restarts included (docs/ABI.md
    "Restarts"; the Rust client's ``JobWatch``). A restarted daemon's status starts again at
    ``sequence`` 1 and ``cycles`` 0 and shows ``job_id`` 0: any of these after the job was seen
    means the daemon that had the job is gone, and ``update`` returns
    ``("failed", JOB_CODE["JOB_DAEMON_RESTARTED"])`` from then on — a job is never resumed.
    ``update(status)`` returns ``(state name, result)``, state ``"other"`` for another job."""

    def __init__(self, job_id: int):
        self.job_id = job_id
        self._last = None
        self._seen = False
        self.restarted = False

    def update(self, s) -> tuple:
        if not self.restarted:
            went_back = self._last is not None and (s.sequence < self._last[0]
                                                    or s.cycles < self._last[1])
            self._last = (s.sequence, s.cycles)
            if went_back or (self._seen and s.job_id == 0):
                self.restarted = True
        if self.restarted:
            return ("failed", JOB_CODE["JOB_DAEMON_RESTARTED"])
        if s.job_id != self.job_id:
            return ("other", s.job_result)
        self._seen = True
        return (JOB_STATE_NAMES.get(s.job_state, "other"), s.job_result)

def ball_omega_alpha(q, qd, qdd):
    """|omega| and |alpha| of a ball joint from its three angles, rates and accelerations
    (docs/ABI.md "Ball joints")."""
    s4, c4, s5, c5 = math.sin(q[0]), math.cos(q[0]), math.sin(q[1]), math.cos(q[1])
    za, zb, zc = (0.0, 0.0, 1.0), (s4, -c4, 0.0), (c4 * s5, s4 * s5, -c5)

    def cross(u, v):
        return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])

    wa = tuple(z * qd[0] for z in za)
    wb = tuple(wa[k] + zb[k] * qd[1] for k in range(3))
    w = [wb[k] + zc[k] * qd[2] for k in range(3)]
    c1, c2 = cross(wa, zb), cross(wb, zc)
    a = [za[k] * qdd[0] + zb[k] * qdd[1] + zc[k] * qdd[2] + c1[k] * qd[1] + c2[k] * qd[2]
         for k in range(3)]
    return math.sqrt(sum(v * v for v in w)), math.sqrt(sum(v * v for v in a))


class CommandChecker:
    """Per-command checks a client can do without the kinematics: header, finiteness, joint
    limits (if given: lists q_min, q_max, qd_max, qdd_max and optionally joint_kind of 36
    values; a ball joint's three angles by |omega| and |alpha|), sequence strictly increasing,
    answered setpoint sequence monotone within a stream."""

    def __init__(self, limits=None, slack=1e-9):
        self.limits, self.slack = limits, slack
        self.commands = self.bad_header = self.non_finite = self.limit_violations = 0
        self.sequence_errors = self.sequence_gaps = self.answer_order_errors = 0
        self.by_status, self.by_state = {}, {}
        self.first_problems = []
        self._last = None

    def _problem(self, c, msg):
        if len(self.first_problems) < 5:
            self.first_problems.append(f"seq {c.sequence} cycle {c.cycle}: {msg}")

    def check(self, c: JointCommand) -> None:
        self.commands += 1
        self.by_status[c.status] = self.by_status.get(c.status, 0) + 1
        self.by_state[c.daemon_state] = self.by_state.get(c.daemon_state, 0) + 1
        if c.abi_version != ABI_VERSION or c.n_joints != MAX_JOINTS or c.n_actuated != 6:
            self.bad_header += 1
            self._problem(c, "bad header")
        p = self._last
        if p is not None:
            if c.sequence <= p.sequence:
                self.sequence_errors += 1
                self._problem(c, f"sequence {c.sequence} after {p.sequence}")
            elif c.sequence != p.sequence + 1:
                self.sequence_gaps += 1
            if (c.setpoint_sequence < p.setpoint_sequence
                    and p.daemon_state == STATE_TRACKING):
                self.answer_order_errors += 1
                self._problem(c, f"answers {c.setpoint_sequence} after {p.setpoint_sequence}")
        self._last = c
        n = min(c.n_joints, MAX_JOINTS)
        values = list(c.q[:n]) + list(c.qd[:n]) + list(c.qdd[:n]) + list(c.x) + [c.h]
        if not all(math.isfinite(v) for v in values):
            self.non_finite += 1
            self._problem(c, "non-finite value")
            return
        if self.limits is not None:
            lim, s = self.limits, 1.0 + self.slack
            kind = lim.get("joint_kind", [JOINT_REVOLUTE] * MAX_JOINTS)
            i = 0
            while i < n:
                if c.q[i] < lim["q_min"][i] or c.q[i] > lim["q_max"][i]:
                    bad = True
                elif kind[i] == JOINT_BALL and i + 2 < n:
                    # Three consecutive angles of one ball joint: |omega|, |alpha| limited.
                    w, a = ball_omega_alpha(c.q[i:i + 3], c.qd[i:i + 3], c.qdd[i:i + 3])
                    bad = w > lim["qd_max"][i] * s or a > lim["qdd_max"][i] * s
                    bad = bad or any(c.q[k] < lim["q_min"][k] or c.q[k] > lim["q_max"][k]
                                     for k in (i + 1, i + 2))
                    i += 2
                else:
                    bad = (abs(c.qd[i]) > lim["qd_max"][i] * s
                           or abs(c.qdd[i]) > lim["qdd_max"][i] * s)
                if bad:
                    self.limit_violations += 1
                    self._problem(c, f"joint {i} outside its limits")
                    break
                i += 1

    def problems(self) -> int:
        return (self.bad_header + self.non_finite + self.limit_violations + self.sequence_errors
                + self.answer_order_errors)


if __name__ == "__main__":
    if sys.argv[1:] == ["layout"]:
        print(json.dumps(layout()))
    else:
        print("usage: motiongen_client.py layout", file=sys.stderr)
        sys.exit(2)
