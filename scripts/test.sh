#!/usr/bin/env bash
# The project's one test command (README "Set-up"; CI runs exactly this through .ci/run):
# installs the Debian packages the tests use, then format check, clippy, and the whole test
# suite in the release profile (one build serves clippy's check and the tests' codegen).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
cargo fmt --all -- --check
cargo clippy --workspace --all-targets --release -- -D warnings
MOTIONGEN_REQUIRE_KDL=1 cargo test --workspace --release "$@"
