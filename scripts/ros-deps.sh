#!/usr/bin/env bash
# ros-deps.sh — install the ROS 1 (ros_comm 1.15, Debian 12 bookworm) run-time packages that
# linefollow's ROS node needs, and optionally make a venv see them.
#
# Usage:  bash scripts/ros-deps.sh [VENV_DIR]
#
#   - Installs (apt-get install -y --no-install-recommends) only the packages that are missing;
#     a second run does nothing but check (idempotent, ~0.1 s).
#   - Runs `apt-get update` only when a package has no install candidate in the current lists.
#   - With VENV_DIR: writes <venv>/lib/python3.X/site-packages/debian-ros.pth containing
#     /usr/lib/python3/dist-packages, so a venv made from another Python 3.11 (e.g. pyenv's)
#     can `import rospy`. .pth paths are appended AFTER the venv's site-packages, so packages
#     pip-installed in the venv (numpy 2, ...) still win over Debian's copies. Run this AFTER your
#     `pip install`s, otherwise pip sees Debian's pyyaml/six/... as already installed.
#
# Measured on this machine (Debian 12, 2 cores), from scratch (all packages below purged):
# 75 packages, 15.3 MB of archives, 169 MB on disk (ros-core pulls the Boost headers): 26 s with
# the archives downloaded, 21 s with them in apt's cache (details in docs/ros-platform.md).
# Re-run with everything installed: ~0.1 s.
#
# Must run as root (CI does) or with sudo available.
set -euo pipefail

PACKAGES=(
  python3-rospy          # rospy client library (pulls python3-genpy, rosgraph, roslib, roscpp-msg)
  python3-rosmaster      # rosmaster (`rosmaster --core` answers in ~0.15 s)
  ros-core               # roscore, rosout, rostopic, rosservice, rosbag, roslaunch
  python3-genpy          # imported at run time by every generated message module
  python3-std-msgs
  python3-std-srvs       # std_srvs/Empty (/gazebo/reset_world)
  python3-sensor-msgs    # sensor_msgs/Image
  python3-geometry-msgs  # geometry_msgs/Twist, Pose
  python3-nav-msgs       # nav_msgs/Odometry
  python3-rosgraph-msgs  # rosgraph_msgs/Clock (/clock, use_sim_time)
  python3-tf2-msgs       # tf2_msgs/TFMessage (/tf, /tf_static of `ros sim`)
  python3-visualization-msgs  # visualization_msgs/MarkerArray (`ros drive --markers`, rviz)
)

log() { printf '[ros-deps] %s\n' "$*"; }

SUDO=()
if [[ $(id -u) -ne 0 ]]; then
  if command -v sudo >/dev/null 2>&1; then SUDO=(sudo); else
    log "error: not root and no sudo"; exit 1; fi
fi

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
  if is_installed "$p"; then :; else missing+=("$p"); fi
done

if ((${#missing[@]} == 0)); then
  log "all ${#PACKAGES[@]} ROS packages already installed"
else
  log "missing: ${missing[*]}"
  need_update=0
  for p in "${missing[@]}"; do
    if ! has_candidate "$p"; then log "no apt candidate for $p"; need_update=1; break; fi
  done
  if ((need_update)); then
    log "running apt-get update"
    "${SUDO[@]}" apt-get update
  fi
  log "apt-get install -y --no-install-recommends ${missing[*]}"
  "${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive \
    apt-get install -y --no-install-recommends "${missing[@]}"
  log "installed"
fi

if (($# >= 1)) && [[ -n "$1" ]]; then
  venv=$1
  py="$venv/bin/python"
  if [[ ! -x "$py" ]]; then log "error: $py not found (not a venv?)"; exit 1; fi
  vx=$("$py" -c 'import sys; print("%d.%d" % sys.version_info[:2])')
  deb=$(/usr/bin/python3 -c 'import sys; print("%d.%d" % sys.version_info[:2])')
  if [[ "$vx" != "$deb" ]]; then
    log "warning: venv Python is $vx but Debian's rospy is built for $deb; imports may fail"
  fi
  site="$venv/lib/python$vx/site-packages"
  if [[ ! -d "$site" ]]; then log "error: $site does not exist"; exit 1; fi
  pth="$site/debian-ros.pth"
  if [[ -f "$pth" ]] && [[ "$(cat "$pth")" == "/usr/lib/python3/dist-packages" ]]; then
    log "$pth already present"
  else
    printf '%s\n' /usr/lib/python3/dist-packages > "$pth"
    log "wrote $pth"
  fi
fi
