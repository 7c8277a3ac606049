#!/usr/bin/env python3
"""Median and worst case of every criterion benchmark, from target/criterion.

Criterion prints the mean's confidence interval; this prints, per benchmark, the median of the
per-iteration times (criterion's `estimates.json`) and the worst and best sample (each sample's
total time / its iteration count, from `sample.json`: a sample's mean, so single-call spikes
inside it are averaged; for per-call worst cases see `motiongen bench step`).

Usage: python3 benches/summarize.py [TARGET_DIR] [--json]
"""
import json
import pathlib
import sys

args = [a for a in sys.argv[1:] if not a.startswith("--")]
root = pathlib.Path(args[0] if args else pathlib.Path(__file__).resolve().parent.parent / "target")
crit = root / "criterion"
rows = []
for est in sorted(crit.glob("**/new/estimates.json")):
    bench_dir = est.parent.parent
    name = str(bench_dir.relative_to(crit))
    e = json.loads(est.read_text())
    s = json.loads((est.parent / "sample.json").read_text())
    per_iter = [t / n for t, n in zip(s["times"], s["iters"])]
    rows.append({
        "bench": name,
        "median_ns": e["median"]["point_estimate"],
        "mean_ns": e["mean"]["point_estimate"],
        "worst_sample_ns": max(per_iter),
        "best_sample_ns": min(per_iter),
        "samples": len(per_iter),
        "iterations": int(sum(s["iters"])),
    })

if "--json" in sys.argv:
    print(json.dumps(rows, indent=1))
    sys.exit(0)


def fmt(ns):
    for unit, f in (("s", 1e9), ("ms", 1e6), ("us", 1e3)):
        if ns >= f:
            return f"{ns / f:.3g} {unit}"
    return f"{ns:.3g} ns"


print(f"{'benchmark':<48} {'median':>10} {'worst sample':>13} {'best sample':>12} {'samples':>8}")
for r in rows:
    print(f"{r['bench']:<48} {fmt(r['median_ns']):>10} {fmt(r['worst_sample_ns']):>13} "
          f"{fmt(r['best_sample_ns']):>12} {r['samples']:>8}")
