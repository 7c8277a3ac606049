#!/usr/bin/env bash
# Install (or remove) the motiongen daemon as a systemd service. See docs/systemd.md.
#
#   scripts/install-service.sh [--no-build] [--dry-run]        install / update
#   scripts/install-service.sh --uninstall [--purge] [--dry-run]
#
# Install: system user/group `motiongen`, /usr/local/bin/motiongen (cargo build --release),
# /etc/systemd/system/motiongen.service and motiongen@.service, /etc/tmpfiles.d/motiongen.conf
# (/tmp/iceoryx2 owned by motiongen), /etc/motiongen/motiongen.toml and robots/ (only if not
# there yet; a changed default is written next to it as *.dist), the docs, daemon-reload.
# It never starts, stops or restarts the daemon (a robot may be moving): it prints what to run.
# Idempotent: run it again after every update.
#
# Uninstall: disables and stops motiongen.service and all motiongen@*.service instances,
# removes what the install put outside /etc/motiongen; --purge also removes /etc/motiongen
# and the motiongen user and group.
#
# --dry-run prints the commands (prefixed with "+") instead of running them; no root needed.
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
USER_NAME=motiongen
BIN_DIR=/usr/local/bin
UNIT_DIR=/etc/systemd/system
TMPFILES_CONF=/etc/tmpfiles.d/motiongen.conf
CONF_DIR=/etc/motiongen
DOC_DIR=/usr/local/share/doc/motiongen
UNITS=(motiongen.service motiongen@.service)

mode=install build=1 dry=0 purge=0
for arg in "$@"; do
  case "$arg" in
    --uninstall) mode=uninstall ;;
    --purge) purge=1 ;;
    --no-build) build=0 ;;
    --dry-run) dry=1 ;;
    -h|--help) sed -n '2,19p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "install-service.sh: unknown option $arg (see --help)" >&2; exit 2 ;;
  esac
done
if [ "$purge" = 1 ] && [ "$mode" != uninstall ]; then
  echo "install-service.sh: --purge only with --uninstall" >&2; exit 2
fi

run() {
  if [ "$dry" = 1 ]; then
    printf '+'; printf ' %q' "$@"; printf '\n'
  else
    "$@"
  fi
}
note() { echo "install-service.sh: $*"; }

if [ "$dry" = 0 ] && [ "$(id -u)" -ne 0 ]; then
  echo "install-service.sh: needs root (try sudo, or --dry-run to see the commands)" >&2
  exit 1
fi

# systemctl only talks to a running systemd; elsewhere (a container, a chroot) the files are
# installed and the systemctl steps are skipped with a note.
have_systemd() { [ -d /run/systemd/system ]; }
systemctl_run() {
  if [ "$dry" = 1 ] || have_systemd; then
    run systemctl "$@"
  else
    note "no running systemd: skipped 'systemctl $*'"
  fi
}

# install FILE to DEST unless DEST exists; if DEST exists and differs, write DEST.dist.
install_keep() {
  local src="$1" dest="$2"
  if [ ! -e "$dest" ]; then
    run install -m 0640 -o root -g "$USER_NAME" "$src" "$dest"
  elif ! cmp -s "$src" "$dest"; then
    run install -m 0640 -o root -g "$USER_NAME" "$src" "$dest.dist"
    note "kept the existing $dest; the shipped default is in $dest.dist"
  fi
}

do_install() {
  # 1. Binary.
  local bin="$REPO/target/release/motiongen"
  if [ "$build" = 1 ]; then
    if [ -n "${SUDO_USER:-}" ] && [ "$SUDO_USER" != root ]; then
      # Build as the invoking user so target/ stays theirs.
      local cargo
      cargo="$(sudo -u "$SUDO_USER" -H bash -lc 'command -v cargo' 2>/dev/null || true)"
      [ -n "$cargo" ] || cargo="$(getent passwd "$SUDO_USER" | cut -d: -f6)/.cargo/bin/cargo"
      (cd "$REPO" && run sudo -u "$SUDO_USER" -H "$cargo" build --release --bin motiongen)
    else
      (cd "$REPO" && run cargo build --release --bin motiongen)
    fi
  fi
  if [ "$dry" = 0 ] && [ ! -x "$bin" ]; then
    echo "install-service.sh: $bin missing: run 'cargo build --release' first" >&2
    exit 1
  fi

  # 2. User and group (system accounts: no home, no login; logind's RemoveIPC= leaves
  #    system users' shared memory alone).
  if ! getent group "$USER_NAME" >/dev/null; then
    run groupadd --system "$USER_NAME"
  fi
  if ! getent passwd "$USER_NAME" >/dev/null; then
    run useradd --system --gid "$USER_NAME" --no-create-home --home-dir /nonexistent \
      --shell /usr/sbin/nologin --comment "motiongen real-time daemon" "$USER_NAME"
  fi

  # 3. Files.
  run install -D -m 0755 -o root -g root "$bin" "$BIN_DIR/motiongen"
  for u in "${UNITS[@]}"; do
    run install -D -m 0644 -o root -g root "$REPO/systemd/$u" "$UNIT_DIR/$u"
  done
  run install -D -m 0644 -o root -g root "$REPO/systemd/motiongen.tmpfiles" "$TMPFILES_CONF"
  run install -D -m 0644 -o root -g root "$REPO/docs/systemd.md" "$DOC_DIR/systemd.md"

  # 4. Config: readable by the service's group, never overwritten.
  run install -d -m 0750 -o root -g "$USER_NAME" "$CONF_DIR"
  if [ -f "$REPO/config/motiongen.toml" ]; then
    install_keep "$REPO/config/motiongen.toml" "$CONF_DIR/motiongen.toml"
  else
    note "config/motiongen.toml not found in the repository: write $CONF_DIR/motiongen.toml yourself"
  fi
  # The config names its robot model relative to itself (robot.file = "robots/..."); a URDF
  # robot file names its URDF beside it.
  if [ -d "$REPO/config/robots" ]; then
    run install -d -m 0750 -o root -g "$USER_NAME" "$CONF_DIR/robots"
    for f in "$REPO"/config/robots/*.toml "$REPO"/config/robots/*.urdf; do
      [ -e "$f" ] || continue
      install_keep "$f" "$CONF_DIR/robots/$(basename "$f")"
    done
  fi

  # 5. /tmp/iceoryx2 for the service user, now (tmpfiles.d repeats it at every boot).
  if [ "$dry" = 1 ] || command -v systemd-tmpfiles >/dev/null; then
    run systemd-tmpfiles --create "$TMPFILES_CONF"
  else
    note "systemd-tmpfiles missing: create /tmp/iceoryx2 (0750 $USER_NAME:$USER_NAME) by hand"
  fi

  systemctl_run daemon-reload
  cat <<EOF
install-service.sh: installed. Next steps (not done automatically):
  edit $CONF_DIR/motiongen.toml (rt.loop_cpus vs. CPUAffinity: docs/systemd.md)
  systemctl enable --now motiongen.service          # one robot, or per robot:
  cp $CONF_DIR/motiongen.toml $CONF_DIR/<robot>.toml && systemctl enable --now motiongen@<robot>.service
  after an update of a running daemon: systemctl restart motiongen.service (robot at rest!)
  clients run as user $USER_NAME (iceoryx2 segments are owner-only): docs/systemd.md
EOF
}

do_uninstall() {
  if [ "$dry" = 1 ] || have_systemd; then
    # Stopping performs the controlled stop of each running daemon.
    run systemctl disable --now motiongen.service || true
    run systemctl stop 'motiongen@*.service' || true
    run systemctl disable motiongen@.service || true
  else
    note "no running systemd: skipped disabling/stopping the units"
  fi
  for u in "${UNITS[@]}"; do
    run rm -f "$UNIT_DIR/$u"
  done
  run rm -f "$TMPFILES_CONF" "$BIN_DIR/motiongen"
  run rm -rf "$DOC_DIR"
  systemctl_run daemon-reload
  if [ "$purge" = 1 ]; then
    run rm -rf "$CONF_DIR"
    if getent passwd "$USER_NAME" >/dev/null; then run userdel "$USER_NAME"; fi
    if getent group "$USER_NAME" >/dev/null; then run groupdel "$USER_NAME"; fi
    note "purged. Leftover iceoryx2 files of the user, if any: /tmp/iceoryx2, /dev/shm/iox2_*"
  else
    note "removed. Kept $CONF_DIR and the $USER_NAME user/group (--purge removes them)"
  fi
}

case "$mode" in
  install) do_install ;;
  uninstall) do_uninstall ;;
esac
