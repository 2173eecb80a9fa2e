# shellcheck shell=bash
# Source me (bash) after ./scripts/setup.sh: activates .venv and the colcon workspace, i.e.
#   source .venv/bin/activate && source ros2_ws/install/setup.bash
# plus a guard against a ROS installation that is already sourced in this shell.
# `source scripts/env.sh --venv-only` activates only .venv (setup.sh builds with that);
# scripts pass --with-workspace (the default) so that their own "$@" is not read here.
# Used by scripts/setup.sh, scripts/test.sh and scripts/quickstart.sh.

_caster_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_caster_ws=1
[[ "${1:-}" == --venv-only ]] && _caster_ws=

if [[ ! -f "$_caster_root/.venv/bin/activate" ||
      ( -n "$_caster_ws" && ! -f "$_caster_root/ros2_ws/install/setup.bash" ) ]]; then
    echo "scripts/env.sh: run ./scripts/setup.sh first (no .venv or ros2_ws/install yet)" >&2
    unset _caster_root _caster_ws
    return 1
fi

# A sourced /opt/ros/<distro> (or another workspace) would shadow the venv's ROS wheels:
# its PYTHONPATH comes before site-packages and its LD_LIBRARY_PATH before the wheels'
# libraries, mixing two builds of rcl/rmw in one process; colcon would also chain it into
# ros2_ws/install/setup.bash. Drop those variables.
if [[ -n "${ROS_DISTRO:-}" && "${AMENT_PREFIX_PATH:-}" != *"$_caster_root/.venv"* ]]; then
    echo "scripts/env.sh: ignoring the ROS environment already sourced in this shell (ROS_DISTRO=$ROS_DISTRO)" >&2
    unset ROS_DISTRO ROS_VERSION ROS_PYTHON_VERSION ROS_ETC_DIR ROS_PACKAGE_PATH \
        AMENT_PREFIX_PATH COLCON_PREFIX_PATH CMAKE_PREFIX_PATH PYTHONPATH LD_LIBRARY_PATH
fi

# Neither script is written for `set -u` (colcon's reads unset variables).
case $- in *u*) _caster_had_u=1; set +u ;; *) _caster_had_u= ;; esac
# shellcheck disable=SC1091
source "$_caster_root/.venv/bin/activate"
if [[ -n "$_caster_ws" ]]; then
    # shellcheck disable=SC1091
    source "$_caster_root/ros2_ws/install/setup.bash"
fi
if [[ -n "$_caster_had_u" ]]; then set -u; fi
unset _caster_root _caster_ws _caster_had_u
