#!/usr/bin/env python3
"""Stream a task trajectory (the Sec. 6.2 milling path) to a running motiongen daemon at 1 kHz.

The trajectory comes from a CSV with one row per period: ``t_s, y0..y4, yd0..yd4, ydd0..ydd4``
(SI units: m, rad and derivatives), e.g. the samples of the control crate's
``TaskTrajectory::sample`` over ``config/scenarios/milling_bezel_30ms.toml`` (tests/e2e_python.rs
writes one). Protocol (as ``motiongen stream``): a ``target`` setpoint to the first row, re-sent
every period until the daemon reports it reached (status 24), then one ``track`` setpoint per
period, the last one flagged end-of-stream (the daemon holds there; no stale stop).
Prints the returned phi_z and cond every 0.5 s and at the end, then a one-line JSON summary
prefixed with ``SUMMARY``.

    motiongen-stream-milling --csv milling.csv --prefix motiongen/hexapod \
        [--limits limits.csv] [--dump commands.bin]

``--limits``: CSV lines ``q_min,v1..v36`` / ``q_max,...`` / ``qd_max,...`` / ``qdd_max,...``
(``inf`` allowed) to check every command against. ``--dump``: write every received
JointCommand's raw 1144 bytes, concatenated, for offline checks.
Exit status: 0 ok, 1 a check failed, 2 no connection / ABI or type mismatch.
"""

import argparse
import json
import math
import sys
import time

import motiongen_client as mg

DEG = math.pi / 180.0


def load_csv(path):
    rows = []
    with open(path) as f:
        for line in f:
            line = line.strip()
            if not line or line[0].isalpha() or line[0] == "#":
                continue
            v = [float(x) for x in line.split(",")]
            if len(v) != 16:
                raise ValueError(f"{path}: expected 16 columns, got {len(v)}")
            rows.append((v[0], v[1:6], v[6:11], v[11:16]))
    if not rows:
        raise ValueError(f"{path}: no samples")
    return rows


def load_limits(path):
    lim = {}
    with open(path) as f:
        for line in f:
            parts = line.strip().split(",")
            if len(parts) == 1 + mg.MAX_JOINTS:
                lim[parts[0]] = [float(x) for x in parts[1:]]
    for k in ("q_min", "q_max", "qd_max", "qdd_max"):
        if k not in lim:
            raise ValueError(f"{path}: no line '{k}' with {mg.MAX_JOINTS} values")
    return lim


def sleep_until(deadline_ns):
    # Coarse sleep, then a short spin: time.sleep alone overshoots 1 ms periods on a VM.
    mg.sleep_until_ns(deadline_ns)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--csv", required=True)
    ap.add_argument("--prefix", default="motiongen/hexapod")
    ap.add_argument("--limits")
    ap.add_argument("--dump")
    ap.add_argument("--period-ms", type=float, default=1.0)
    ap.add_argument("--connect-timeout", type=float, default=10.0)
    ap.add_argument("--print-every", type=float, default=0.5, help="s of trajectory time")
    a = ap.parse_args()

    rows = load_csv(a.csv)
    limits = load_limits(a.limits) if a.limits else None
    try:
        client = mg.Client.connect(a.prefix, wait_s=a.connect_timeout)
    except mg.ConnectError as e:
        print(f"motiongen-stream-milling: cannot connect to '{a.prefix}': {e}", file=sys.stderr)
        return 2
    if limits is None:
        # No limits file: the daemon's own (robot-info service).
        limits = client.robot_info(wait_s=2.0).limits()
    chk = mg.CommandChecker(limits)
    dump = [] if a.dump else None
    period = int(round(a.period_ms * 1e6))
    last = None
    max_cond = 0.0

    # While streaming, commands are only collected (the per-command checks cost Python time
    # that would make the 1 ms sender late); every one is checked, in order, after the stream.
    received = []

    def absorb(cmds):
        nonlocal last
        if cmds:
            received.extend(cmds)
            last = cmds[-1]

    def receive():
        absorb(client.receive_commands())

    def check_all():
        nonlocal max_cond
        for c in received:
            chk.check(c)
            if dump is not None:
                dump.append(bytes(c))
            if c.daemon_state == mg.STATE_TRACKING and math.isfinite(c.h):
                max_cond = max(max_cond, c.h)
        received.clear()

    def line(t, c):
        print(f"t {t:7.2f} s  phi_z {c.x[5] / DEG:8.2f} deg  cond {c.h:8.2f}  "
              f"state {mg.STATE_NAMES.get(c.daemon_state, '?')}  status {c.status}", flush=True)

    # 1. Approach the start with a target setpoint, re-sent every period until status 24.
    t_start = time.monotonic()
    seq, reached = client.approach(rows[0][1], 1, period_s=a.period_ms * 1e-3, timeout_s=30.0,
                                   on_commands=absorb)
    if not reached:
        print("motiongen-stream-milling: the daemon did not reach the start within 30 s",
              file=sys.stderr)
        return 1
    approach_s = time.monotonic() - t_start
    print(f"at the start after {approach_s:.3f} s; tracking {len(rows)} samples "
          f"({rows[-1][0] - rows[0][0]:.2f} s)", flush=True)

    # 2. Track: one setpoint per period, to absolute deadlines.
    late = 0
    t0 = mg.monotonic_ns() + period
    next_print = 0.0
    first_track = seq
    for k, (t, y, yd, ydd) in enumerate(rows):
        deadline = t0 + k * period
        sleep_until(deadline)
        if mg.monotonic_ns() > deadline + period:
            late += 1
        client.track(seq, y, yd, ydd, end_of_stream=k == len(rows) - 1)
        seq += 1
        receive()
        if last is not None and t >= next_print:
            line(t, last)
            next_print += a.print_every
    wall = (mg.monotonic_ns() - t0) * 1e-9
    # 3. The last answers.
    t_end = time.monotonic()
    while time.monotonic() - t_end < 0.1:
        time.sleep(0.002)
        receive()
    status = client.latest_status()
    check_all()
    if last is not None:
        line(rows[-1][0], last)
    if dump is not None:
        with open(a.dump, "wb") as f:
            f.write(b"".join(dump))
    summary = {
        "setpoints_sent": seq - 1,
        "track_setpoints": seq - first_track,
        "commands_received": chk.commands,
        "answered_track": bool(last is not None and last.setpoint_sequence >= first_track),
        "bad_header": chk.bad_header,
        "non_finite": chk.non_finite,
        "limit_violations": chk.limit_violations,
        "limits_checked": limits is not None,
        "sequence_errors": chk.sequence_errors,
        "sequence_gaps": chk.sequence_gaps,
        "answer_order_errors": chk.answer_order_errors,
        "foreign_abi_commands": client.foreign_abi_commands,
        "by_status": {str(k): v for k, v in sorted(chk.by_status.items())},
        "by_state": {mg.STATE_NAMES.get(k, str(k)): v for k, v in sorted(chk.by_state.items())},
        "late_sends": late,
        "approach_s": approach_s,
        "track_wall_s": wall,
        "final_phi_z_deg": last.x[5] / DEG if last is not None else None,
        "final_cond": last.h if last is not None else None,
        "max_cond": max_cond,
        "last_command_sequence": last.sequence if last is not None else None,
        "daemon_status": status.as_dict() if status is not None else None,
        "first_problems": chk.first_problems,
    }
    print(f"final: phi_z {summary['final_phi_z_deg']:.2f} deg, cond {summary['final_cond']:.2f}; "
          f"{chk.commands} commands, {chk.problems()} failed checks, {late} late sends")
    print("SUMMARY " + json.dumps(summary), flush=True)
    client.close()
    return 0 if chk.problems() == 0 and chk.commands > 0 else 1


if __name__ == "__main__":
    sys.exit(main())
