#!/usr/bin/python3
"""Reference kinematics of a 6R DH arm from Orocos KDL (PyKDL), for tests/serial_kdl.rs.

Builds the chain in KDL, draws `count` random joint configurations (and joint rates) from
`random.Random(seed)` and prints, as one JSON object on stdout, for each sample:
  q, qd          joint angles (rad) and rates (rad/s) that were used,
  fk             4x4 homogeneous pose of the tool frame in the robot base frame (row-major, m),
  jacobian       6x6 ChainJntToJacSolver Jacobian (rows vx vy vz wx wy wz): KDL's reference point
                 is the origin of the chain's end frame (= the tool point) and both parts are
                 expressed in the chain's base frame,
  jdot_qdot      ChainJntToJacDotSolver J-dot*qd (hybrid representation: same reference point and
                 frame as `jacobian`).

Usage: /usr/bin/python3 tests/kdl_reference.py --seed 1 --count 50 [--model JSON]
The model JSON has keys convention ("standard" | "modified"), a_m, alpha_rad, d_m,
theta_offset_rad (6 each), base and tool (16 numbers each, 4x4 row-major); default: UR5 with
identity base and tool. Joint angle i of the DH table is q_i + theta_offset_rad[i].
Needs Debian's python3-pykdl; exits with status 3 and a message on stderr if it is missing.
"""

import argparse
import json
import math
import random
import sys

try:
    import PyKDL as kdl
except ImportError as e:  # pragma: no cover - reported to the Rust test
    print(f"PyKDL not importable: {e}", file=sys.stderr)
    sys.exit(3)

UR5 = {
    "convention": "standard",
    "a_m": [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0],
    "alpha_rad": [math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0],
    "d_m": [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823],
    "theta_offset_rad": [0.0] * 6,
    "base": [1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0],
    "tool": [1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0],
}


def frame_from_rowmajor(m):
    cols = [kdl.Vector(m[0 + c], m[4 + c], m[8 + c]) for c in range(3)]
    return kdl.Frame(kdl.Rotation(*cols), kdl.Vector(m[3], m[7], m[11]))


def frame_to_rows(f):
    return [[f.M[r, 0], f.M[r, 1], f.M[r, 2], f.p[r]] for r in range(3)] + [[0.0, 0.0, 0.0, 1.0]]


def build_chain(model):
    """KDL segment = Joint.pose(q) * f_tip, so each segment starts with the joint's RotZ.

    Joint offsets are not put into kdl.Joint: KDL's Segment constructor re-expresses f_tip
    relative to joint.pose(0), which cancels the offset. The caller adds them to q instead."""
    a, al, d = model["a_m"], model["alpha_rad"], model["d_m"]
    base, tool = frame_from_rowmajor(model["base"]), frame_from_rowmajor(model["tool"])
    chain = kdl.Chain()
    if model["convention"] == "standard":
        # Frame.DH(a, alpha, d, theta) = RotZ(theta) TransZ(d) TransX(a) RotX(alpha).
        chain.addSegment(kdl.Segment(kdl.Joint(kdl.Joint.Fixed), base))
        for i in range(6):
            tip = kdl.Frame.DH(a[i], al[i], d[i], 0.0)
            if i == 5:
                tip = tip * tool
            chain.addSegment(kdl.Segment(kdl.Joint(kdl.Joint.RotZ), tip))
    elif model["convention"] == "modified":
        # Frame.DH_Craig1989(a, alpha, d, theta) = RotX(alpha) TransX(a) RotZ(theta) TransZ(d):
        # split each link after its RotX TransX, so the joint's RotZ leads a segment.
        chain.addSegment(
            kdl.Segment(kdl.Joint(kdl.Joint.Fixed), base * kdl.Frame.DH_Craig1989(a[0], al[0], 0.0, 0.0))
        )
        for i in range(6):
            tip = kdl.Frame.DH_Craig1989(0.0, 0.0, d[i], 0.0)
            tip = tip * (kdl.Frame.DH_Craig1989(a[i + 1], al[i + 1], 0.0, 0.0) if i < 5 else tool)
            chain.addSegment(kdl.Segment(kdl.Joint(kdl.Joint.RotZ), tip))
    else:
        raise ValueError(f"unknown convention {model['convention']!r}")
    return chain


def direct_product(model, q):
    """base * A1 ... A6 * tool from KDL's own DH frames, to check the chain regrouping."""
    f = frame_from_rowmajor(model["base"])
    dh = kdl.Frame.DH if model["convention"] == "standard" else kdl.Frame.DH_Craig1989
    for i in range(6):
        f = f * dh(model["a_m"][i], model["alpha_rad"][i], model["d_m"][i], q[i] + model["theta_offset_rad"][i])
    return f * frame_from_rowmajor(model["tool"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--count", type=int, default=50)
    ap.add_argument("--model", type=str, default=None, help="model JSON (default: UR5)")
    args = ap.parse_args()
    model = json.loads(args.model) if args.model else UR5

    chain = build_chain(model)
    assert chain.getNrOfJoints() == 6
    fk_solver = kdl.ChainFkSolverPos_recursive(chain)
    jac_solver = kdl.ChainJntToJacSolver(chain)
    jacdot_solver = kdl.ChainJntToJacDotSolver(chain)
    jacdot_solver.setRepresentation(kdl.ChainJntToJacDotSolver.HYBRID)

    rng = random.Random(args.seed)
    samples = []
    for _ in range(args.count):
        q = [rng.uniform(-math.pi, math.pi) for _ in range(6)]
        qd = [rng.uniform(-3.0, 3.0) for _ in range(6)]
        qk, qdk = kdl.JntArray(6), kdl.JntArray(6)
        for i in range(6):
            qk[i], qdk[i] = q[i] + model["theta_offset_rad"][i], qd[i]
        f = kdl.Frame()
        if fk_solver.JntToCart(qk, f) < 0:
            raise RuntimeError("KDL FK failed")
        if not kdl.Equal(f, direct_product(model, q), 1e-12):
            raise RuntimeError("KDL chain does not reproduce the DH product")
        jac = kdl.Jacobian(6)
        if jac_solver.JntToJac(qk, jac) < 0:
            raise RuntimeError("KDL Jacobian failed")
        tw = kdl.Twist()
        if jacdot_solver.JntToJacDot(kdl.JntArrayVel(qk, qdk), tw) < 0:
            raise RuntimeError("KDL JacDot failed")
        samples.append(
            {
                "q": q,
                "qd": qd,
                "fk": frame_to_rows(f),
                "jacobian": [[jac[r, c] for c in range(6)] for r in range(6)],
                "jdot_qdot": [tw.vel[0], tw.vel[1], tw.vel[2], tw.rot[0], tw.rot[1], tw.rot[2]],
            }
        )
    json.dump({"kdl": "PyKDL " + getattr(kdl, "__version__", "?"), "samples": samples}, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
