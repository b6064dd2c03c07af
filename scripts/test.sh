#!/usr/bin/env bash
# The test command: sets up (venv, wheels, colcon build) if needed, lints, runs pytest.
# Extra arguments go to pytest (e.g. scripts/test.sh -k bag).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$root/scripts/setup.sh"
venv="$root/.venv"
export AMENT_PREFIX_PATH="$venv" ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
cd "$root"
"$venv/bin/ruff" check .
"$venv/bin/ruff" format --check .
"$venv/bin/python" -m pytest "$@"
