# Enter the h4 environment:   source env.sh
#
# Activates .venv (made by `make setup`), puts the venv prefix on the ament and CMake prefix
# paths (the ROS wheels install there, so this is how the ament index finds std_msgs),
# sources the colcon workspace in install/, keeps DDS discovery on this machine
# (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless already set) and points Fast DDS at
# config/fastdds.xml (unless FASTRTPS_DEFAULT_PROFILES_FILE is set). Works from any directory.

_h4_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
if [ ! -x "$_h4_root/.venv/bin/python" ]; then
    echo "h4: $_h4_root/.venv is missing: run 'make setup' first" >&2
    return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
source "$_h4_root/.venv/bin/activate"
_h4_prefix="$_h4_root/.venv"
case ":${AMENT_PREFIX_PATH:-}:" in *":$_h4_prefix:"*) ;; *)
    export AMENT_PREFIX_PATH="$_h4_prefix${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;; esac
case ":${CMAKE_PREFIX_PATH:-}:" in *":$_h4_prefix:"*) ;; *)
    export CMAKE_PREFIX_PATH="$_h4_prefix${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}" ;; esac
if [ -f "$_h4_root/install/setup.bash" ]; then
    # colcon's setup scripts read unset variables: relax `set -u` while sourcing them.
    case $- in *u*) _h4_nounset=1; set +u ;; *) _h4_nounset= ;; esac
    # shellcheck disable=SC1091
    source "$_h4_root/install/setup.bash"
    [ -n "$_h4_nounset" ] && set -u
    unset _h4_nounset
fi
# `h4`, the operator's command line; and without the ROS 2 command-line tools (a pip
# install), a minimal `ros2 run` stands in.
case ":$PATH:" in *":$_h4_root/tools/bin:"*) ;; *) export PATH="$_h4_root/tools/bin:$PATH" ;; esac
if ! command -v ros2 >/dev/null 2>&1; then
    export PATH="$_h4_root/tools/ros2-shim:$PATH"
fi
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# Fast DDS discovery settings of every h4 process (config/fastdds.xml says why).
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$_h4_root/config/fastdds.xml}"
export H4_ROOT="$_h4_root"
unset _h4_root _h4_prefix
