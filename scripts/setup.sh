#!/usr/bin/env bash
# One-time machine set-up for tests and benchmarks: Debian packages used by the test suite
# (Orocos KDL's Python bindings for the independent serial-arm check; systemd for
# `systemd-analyze verify` of the unit files). Idempotent; needs root (or sudo).
set -euo pipefail
pkgs=(python3-pykdl python3-venv systemd)
missing=()
for p in "${pkgs[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
