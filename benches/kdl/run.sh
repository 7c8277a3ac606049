#!/usr/bin/env bash
# UR5: Orocos KDL (Debian liborocos-kdl-dev) vs motiongen, measured side by side in one run.
#
# Builds benches/kdl/kdl_bench.cpp with g++ (only if KDL's headers are installed), then runs it
# and our side (`cargo bench --bench kdl_ours`) alternately ROUNDS times each, on the same seeded
# inputs, and prints one JSON object: each side's per-call medians and worst batches (median of
# the per-round medians, worst of the per-round maxima), the checksums of both sides, and the
# ratios KDL time / our time.
#
# Usage: benches/kdl/run.sh [--rounds R] [--n N] [--pin CPU]
#   --pin CPU   run both sides under `taskset -c CPU` (default: not pinned)
# Needs: g++, liborocos-kdl-dev (apt-get install g++ liborocos-kdl-dev), python3, cargo.
# Not part of CI.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
rounds=3
n=4096
pin=""
while [[ $# -gt 0 ]]; do
  case "$1" in
    --rounds) rounds="$2"; shift 2 ;;
    --n) n="$2"; shift 2 ;;
    --pin) pin="$2"; shift 2 ;;
    *) echo "usage: $0 [--rounds R] [--n N] [--pin CPU]" >&2; exit 2 ;;
  esac
done

if [[ ! -f /usr/include/kdl/chain.hpp ]]; then
  echo "Orocos KDL headers not found: apt-get install liborocos-kdl-dev" >&2
  exit 3
fi
command -v g++ >/dev/null || { echo "g++ not found: apt-get install g++" >&2; exit 3; }

out="$root/target/kdl_bench"
mkdir -p "$out"
# -O2 -DNDEBUG: the release flags Debian builds KDL itself with; no -march=native, as on our
# side (the Rust release profile targets baseline x86-64 too).
cflags="$(pkg-config --cflags orocos-kdl 2>/dev/null || echo -I/usr/include/eigen3)"
libs="$(pkg-config --libs orocos-kdl 2>/dev/null || echo -lorocos-kdl)"
# shellcheck disable=SC2086
g++ -std=c++17 -O2 -DNDEBUG $cflags -o "$out/kdl_bench" "$here/kdl_bench.cpp" $libs

(cd "$root" && cargo bench --bench kdl_ours --no-run -q)

run() {
  if [[ -n "$pin" ]]; then taskset -c "$pin" "$@"; else "$@"; fi
}

: >"$out/kdl.jsonl"
: >"$out/ours.jsonl"
for ((r = 0; r < rounds; r++)); do
  run "$out/kdl_bench" --n "$n" >>"$out/kdl.jsonl"
  (cd "$root" && run cargo bench -q --bench kdl_ours -- --n "$n") >>"$out/ours.jsonl"
done

python3 - "$out/kdl.jsonl" "$out/ours.jsonl" <<'PY'
import json, statistics, sys

kdl = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
ours = [json.loads(l) for l in open(sys.argv[2]) if l.strip()]

def merge(runs, key):
    return {
        "median_ns": statistics.median(r[key]["median_ns"] for r in runs),
        "worst_ns": max(r[key]["max_ns"] for r in runs),
        "p99_ns": statistics.median(r[key]["p99_ns"] for r in runs),
    }

k = {key: merge(kdl, key) for key in ("fk", "jac", "pinv", "fk_jac_pinv")}
o = {key: merge(ours, key) for key in ("fk", "jac", "fk_jac_lu", "fk_jac_svd", "step", "step_x")}
ck_ok = all(
    abs(a["checksum"][c] - b["checksum"][c]) <= 1e-9 * max(1.0, abs(a["checksum"][c]))
    for a in kdl for b in ours for c in ("fk", "jac")
)
ref = k["fk_jac_pinv"]["median_ns"]
ratio = lambda kk, oo: k[kk]["median_ns"] / o[oo]["median_ns"]
res = {
    "rounds": len(kdl),
    "kdl": k,
    "motiongen": o,
    "checksums_match": ck_ok,
    "checksum_kdl": kdl[0]["checksum"],
    "checksum_motiongen": ours[0]["checksum"],
    "ratio_kdl_over_ours": {
        "fk": ratio("fk", "fk"),
        "jac": ratio("jac", "jac"),
        "fk_jac_pinv_vs_fk_jac_lu": ratio("fk_jac_pinv", "fk_jac_lu"),
        "fk_jac_pinv_vs_fk_jac_svd": ratio("fk_jac_pinv", "fk_jac_svd"),
        "fk_jac_pinv_vs_step": ratio("fk_jac_pinv", "step"),
        "fk_jac_pinv_vs_step_x": ratio("fk_jac_pinv", "step_x"),
    },
}
print(json.dumps(res, indent=1))
sys.exit(0 if ck_ok else 1)
PY
