#!/usr/bin/env bash
# Run a command with the workspace environment: ROS (apt or venv) and the built overlay.
#   tools/ros_env.sh python3 -m pytest ...
set -eo pipefail
top=$(cd "$(dirname "$0")/.." && pwd)
# shellcheck disable=SC1091
source "$top/.venv/ros_env.sh"
if [ -f "$top/install/local_setup.bash" ]; then
  # shellcheck disable=SC1091
  source "$top/install/local_setup.bash"
fi
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
exec "$@"
