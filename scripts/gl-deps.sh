#!/usr/bin/env bash
# gl-deps.sh — install the Debian packages MuJoCo needs to render its camera without a display:
# EGL with Mesa's software rasteriser (MUJOCO_GL=egl, linefollow's default) and OSMesa as the
# fallback (MUJOCO_GL=osmesa).
#
# Usage:  bash scripts/gl-deps.sh
#
#   - Installs (apt-get install -y --no-install-recommends) only the packages that are missing;
#     a second run does nothing but check (idempotent).
#   - Runs `apt-get update` only when a package has no install candidate in the current lists.
#   - Not root and no sudo: says what is missing and exits 0 (the MuJoCo tests then skip, each
#     naming what to install), so `make test` still runs everything else.
set -euo pipefail

PACKAGES=(
  libegl1          # the EGL loader (libglvnd)
  libegl-mesa0     # Mesa's EGL vendor: a surfaceless device without a display
  libgl1-mesa-dri  # Mesa's drivers, among them the software rasteriser (llvmpipe)
  libgl1           # the GL loader PyOpenGL and MuJoCo open
  libosmesa6       # OSMesa, the fallback: MUJOCO_GL=osmesa
)

log() { printf '[gl-deps] %s\n' "$*"; }

is_installed() {
  [[ "$(dpkg-query -W -f='${db:Status-Status}' "$1" 2>/dev/null || true)" == "installed" ]]
}
has_candidate() {
  local c
  c=$(apt-cache policy "$1" 2>/dev/null | awk '/Candidate:/ {print $2}')
  [[ -n "$c" && "$c" != "(none)" ]]
}

missing=()
for p in "${PACKAGES[@]}"; do
  if ! is_installed "$p"; then missing+=("$p"); fi
done
if ((${#missing[@]} == 0)); then
  log "all ${#PACKAGES[@]} GL packages already installed"
  exit 0
fi
log "missing: ${missing[*]}"

SUDO=()
if [[ $(id -u) -ne 0 ]]; then
  if command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then SUDO=(sudo -n); else
    log "not root and no sudo: install them yourself (apt-get install ${missing[*]})"; exit 0; fi
fi
for p in "${missing[@]}"; do
  if ! has_candidate "$p"; then
    log "no apt candidate for $p: running apt-get update"
    "${SUDO[@]}" apt-get update
    break
  fi
done
log "apt-get install -y --no-install-recommends ${missing[*]}"
"${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive \
  apt-get install -y --no-install-recommends "${missing[@]}"
log "installed"
