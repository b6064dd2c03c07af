#!/usr/bin/env bash
# The main job: set up if needed, then run a simulated transformation with the
# controller, simulator and recorder as separate ROS 2 processes in lockstep sim
# time; writes runs/<timestamp>/ (bag, figures, summary) and prints where.
# Extra arguments go to the demo (see: .venv/bin/python -m wheelarm_tools.demo --help).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$root/scripts/setup.sh"
export AMENT_PREFIX_PATH="$root/.venv" ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
cd "$root"
exec "$root/.venv/bin/python" -m wheelarm_tools.demo --runs-dir "$root/runs" "$@"
