#!/usr/bin/env bash
# System packages the pipeline needs: a Vulkan CPU driver (lavapipe) from Mesa >= 24.3, the Vulkan loader, libusb.
# Idempotent: when everything is already in place it returns in well under a second.
# Debian 13 (trixie): stock packages. Debian 12 (bookworm): mesa-vulkan-drivers from bookworm-backports.
set -euo pipefail

MIN_MESA="24.3"
PKGS=(mesa-vulkan-drivers libvulkan1 libusb-1.0-0 libegl1 libgl1)

log() { echo "[setup-system] $*"; }

mesa_version() {
  dpkg-query -W -f='${Status} ${Version}\n' mesa-vulkan-drivers 2>/dev/null \
    | awk '$3 == "installed" {print $4}' | sed -E 's/^[0-9]+://; s/[-+~].*$//'
}

version_ge() { [ "$(printf '%s\n%s\n' "$2" "$1" | sort -V | head -n1)" = "$2" ]; }

all_installed() {
  local p
  for p in "${PKGS[@]}"; do
    dpkg-query -W -f='${Status}\n' "$p" 2>/dev/null | grep -q "install ok installed" || return 1
  done
  local v; v=$(mesa_version)
  [ -n "$v" ] && version_ge "$v" "$MIN_MESA"
}

if all_installed; then
  log "ok: mesa-vulkan-drivers $(mesa_version) (>= $MIN_MESA), libvulkan1, libusb-1.0-0 present"
  exit 0
fi

if ! command -v apt-get >/dev/null; then
  log "ERROR: apt-get not found. Install by hand: Mesa >= $MIN_MESA Vulkan drivers (lavapipe), libvulkan1, libusb-1.0."
  exit 1
fi

SUDO=""
if [ "$(id -u)" != "0" ]; then
  if command -v sudo >/dev/null; then SUDO="sudo"; else log "ERROR: need root (or sudo) to install ${PKGS[*]}"; exit 1; fi
fi

. /etc/os-release
codename="${VERSION_CODENAME:-}"
log "installing system packages on ${PRETTY_NAME:-unknown} ($codename)"
export DEBIAN_FRONTEND=noninteractive

target_args=()
if [ "$codename" = "bookworm" ]; then
  # Debian 12's Mesa is 22.3: lavapipe there lacks an extension SAPIEN 3 needs. Backports carries a new enough one.
  if ! grep -rqs "bookworm-backports" /etc/apt/sources.list /etc/apt/sources.list.d/; then
    log "adding bookworm-backports to apt's sources"
    echo "deb http://deb.debian.org/debian bookworm-backports main" | $SUDO tee /etc/apt/sources.list.d/bookworm-backports.list >/dev/null
  fi
  target_args=(-t bookworm-backports)
fi

$SUDO apt-get update -qq
# Mesa's packages must come from one release: pull the whole Mesa family from backports together.
if [ "$codename" = "bookworm" ]; then
  $SUDO apt-get install -y -qq "${target_args[@]}" mesa-vulkan-drivers libvulkan1 libegl-mesa0 libgl1-mesa-dri \
    libglx-mesa0 libgbm1 >/dev/null
  $SUDO apt-get install -y -qq libusb-1.0-0 libegl1 libgl1 >/dev/null
else
  $SUDO apt-get install -y -qq "${PKGS[@]}" >/dev/null
fi

v=$(mesa_version)
if [ -z "$v" ] || ! version_ge "$v" "$MIN_MESA"; then
  log "ERROR: mesa-vulkan-drivers is '${v:-missing}', need >= $MIN_MESA for SAPIEN's CPU rendering (lavapipe)."
  exit 1
fi
log "ok: mesa-vulkan-drivers $v installed"
