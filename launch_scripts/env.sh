# shellcheck shell=bash
# Source this file for a shell that runs vspeed_ros on a machine without ROS
# from apt:  source launch_scripts/env.sh
# It activates .venv (ROS 2 Jazzy from PyPI wheels), the colcon install/
# overlay, the Fast DDS profile, loopback-only discovery and a domain id, and
# puts the package's executables (flow_node, estimate, ...) on PATH.
_vspeed_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ ! -x "$_vspeed_root/.venv/bin/python" ] || [ ! -f "$_vspeed_root/install/setup.bash" ]; then
  echo "vspeed_ros: no environment in $_vspeed_root; run 'make setup' first" >&2
  return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
source "$_vspeed_root/.venv/bin/activate"
# The wheels install message packages into the venv prefix: it is the
# underlay that install/setup.bash extends.
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
# colcon's setup scripts read unset variables: allow that while sourcing
# them even from a `set -u` shell, then restore the caller's setting.
case $- in *u*) _vspeed_nounset=1; set +u ;; *) _vspeed_nounset= ;; esac
# shellcheck disable=SC1091
source "$_vspeed_root/install/setup.bash"
if [ -n "$_vspeed_nounset" ]; then set -u; fi
export PATH="$_vspeed_root/install/vspeed_ros/lib/vspeed_ros:$PATH"
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$_vspeed_root/config/fastdds_profile.xml}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# DDS stays on this machine unless the caller chose otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
# A domain id of this shell's own (0-232), so parallel sessions do not meet.
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( $$ % 200 + 20 ))}"
export VSPEED_ROOT="$_vspeed_root"
unset _vspeed_root _vspeed_nounset
