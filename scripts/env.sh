# Environment of the flutter-str workspace. Source it from bash:  . scripts/env.sh
# Activates the project venv (ROS 2 Jazzy wheels) and, when built, the colcon overlay.
# Safe to source more than once. Does not use `set -u` (colcon's setup.bash breaks under it).

FLUTTER_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export FLUTTER_ROOT
export VIRTUAL_ENV="$FLUTTER_ROOT/.venv"
case ":$PATH:" in
  *":$VIRTUAL_ENV/bin:"*) ;;
  *) export PATH="$VIRTUAL_ENV/bin:$PATH" ;;
esac
# The venv is the underlay: ament index look-ups and CMake must both see it, and
# AMENT_PREFIX_PATH must be set before the overlay's setup.bash is sourced.
case ":${AMENT_PREFIX_PATH:-}:" in
  *":$VIRTUAL_ENV:"*) ;;
  *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac
case ":${CMAKE_PREFIX_PATH:-}:" in
  *":$VIRTUAL_ENV:"*) ;;
  *) export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}" ;;
esac
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
if [ -f "$FLUTTER_ROOT/ros2_ws/install/setup.bash" ]; then
  # shellcheck disable=SC1091
  . "$FLUTTER_ROOT/ros2_ws/install/setup.bash"
fi
# The project's executables on PATH, where `ros2 run PKG EXE` finds them: ament_python
# installs console scripts in `<prefix>/lib/<pkg>/`, not in a bin/ folder, so without this
# `run_scenario`, `analyze`, `bag_info`, ... are not found. Every package of the overlay that
# is in the ament index and has such a folder is added: a new package or executable needs
# nothing here.
for _flutter_lib in "$FLUTTER_ROOT"/ros2_ws/install/*/lib/*/; do
  _flutter_lib="${_flutter_lib%/}"
  _flutter_pkg="${_flutter_lib##*/}"
  _flutter_prefix="${_flutter_lib%/lib/*}"
  [ "${_flutter_prefix##*/}" = "$_flutter_pkg" ] || continue  # lib/python3.11 and the like
  [ -f "$_flutter_prefix/share/ament_index/resource_index/packages/$_flutter_pkg" ] || continue
  case ":$PATH:" in
    *":$_flutter_lib:"*) ;;
    *) PATH="$_flutter_lib:$PATH" ;;
  esac
done
export PATH
unset _flutter_lib _flutter_pkg _flutter_prefix
