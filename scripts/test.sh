#!/usr/bin/env bash
# The test command: sets up (venv, wheels, colcon build) if needed, lints, runs pytest.
# Extra arguments go to pytest (e.g. scripts/test.sh -k bag). The tests run on three
# pytest-xdist workers, a test module each at a time (WHEELARM_TEST_WORKERS=0: in one
# process; conftest gives each worker its own ROS domain ids). Three on two cores: the
# third fills the real-time waits (recorders, players, watch timeouts) of the other two.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$root/scripts/setup.sh"
venv="$root/.venv"
export AMENT_PREFIX_PATH="$venv" ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# .pyc files written and read: set, each worker's collection compiles the sources and
# rewrites the tests' asserts again (11-12 s, not 5-6 s), and so does every process it starts
unset PYTHONDONTWRITEBYTECODE
cd "$root"
"$venv/bin/ruff" check .
"$venv/bin/ruff" format --check .
workers=${WHEELARM_TEST_WORKERS:-3}
xdist=()
if [ "$workers" != 0 ]; then
    # the modules in conftest's order (LONG_MODULES first), not xdist's (the most tests first)
    xdist=(-n "$workers" --dist loadfile --no-loadscope-reorder)
fi
# the 25 longest steps at the end of the log: where the time of a slow run went
"$venv/bin/python" -m pytest "${xdist[@]}" --durations=25 "$@"
