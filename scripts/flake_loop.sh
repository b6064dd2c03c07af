#!/usr/bin/env bash
# Flake hunting, not part of CI: run the test command N times and list the tests that
# failed in each run, optionally with busy processes competing for the CPUs.
#
#   bash scripts/flake_loop.sh [-n N] [--load K] [--pytest-only] [--keep DIR] [--] [PYTEST_ARGS...]
#
#   -n, --runs N     how many runs (default 10)
#   --load K         start K busy loops (`yes > /dev/null`) beside the tests for the whole
#                    loop and kill them at the end (default 0)
#   --pytest-only    run only the pytest part of the test command (same environment), not
#                    scripts/test.sh's set-up and ruff; for when the tree is mid-edit
#   --keep DIR       keep each run's output as DIR/run-<i>.log (default: a temporary
#                    directory, removed at the end)
#   PYTEST_ARGS      passed on to the test command, which passes them to pytest,
#                    e.g. `bash scripts/flake_loop.sh -n 3 --load 2 -- test/test_node_controller.py`
#
# Prints one line per run (exit status, pytest's counts, the failed test ids) and a total
# at the end: how many runs failed and how often each test failed. A node process of this
# tree still running after a run (a leak) fails that run too, and is killed. Exit status 0
# if every run passed, 1 otherwise.
set -uo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
runs=10
load=0
pytest_only=0
keep=""

usage() { sed -n '2,20p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; }

while [ $# -gt 0 ]; do
  case "$1" in
    -n | --runs) runs=${2:?"$1 needs a number"}; shift 2 ;;
    --load) load=${2:?"--load needs a number"}; shift 2 ;;
    --pytest-only) pytest_only=1; shift ;;
    --keep) keep=${2:?"--keep needs a directory"}; shift 2 ;;
    -h | --help) usage; exit 0 ;;
    --) shift; break ;;
    *) break ;;
  esac
done
for v in "$runs" "$load"; do
  case "$v" in
    '' | *[!0-9]*) echo "flake_loop: not a number: '$v'" >&2; exit 2 ;;
  esac
done
[ "$runs" -ge 1 ] || { echo "flake_loop: -n must be at least 1" >&2; exit 2; }

if [ -n "$keep" ]; then
  mkdir -p "$keep" || exit 2
  logs=$keep
else
  logs=$(mktemp -d "${TMPDIR:-/tmp}/flake_loop.XXXXXX") || exit 2
fi

# The busy loops and the running test command: started here, killed by their own pids on
# any exit (also on Ctrl-C or a TERM).
load_pids=()
test_pid=""
cleanup() {
  if [ -n "$test_pid" ] && kill -0 "$test_pid" 2>/dev/null; then
    pkill -TERM -P "$test_pid" 2>/dev/null # pytest, the child of the test command's shell
    kill -TERM "$test_pid" 2>/dev/null
    wait "$test_pid" 2>/dev/null
  fi
  if [ ${#load_pids[@]} -gt 0 ]; then
    kill "${load_pids[@]}" 2>/dev/null
    wait "${load_pids[@]}" 2>/dev/null
    load_pids=()
  fi
  [ -n "$keep" ] || rm -rf "$logs"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM
for _ in $(seq 1 "$load"); do
  yes > /dev/null &
  load_pids+=("$!")
done

run_tests() {
  if [ "$pytest_only" -eq 1 ]; then
    (
      cd "$root" &&
        AMENT_PREFIX_PATH="$root/.venv" ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
          "$root/.venv/bin/python" -m pytest "$@"
    )
  else
    bash "$root/scripts/test.sh" "$@"
  fi
}

if [ "$pytest_only" -eq 1 ]; then what="pytest only"; else what="scripts/test.sh"; fi
[ $# -gt 0 ] && what="$what, args:$(printf ' %q' "$@")"
echo "flake_loop: $runs run(s), load $load, $what"
failed_runs=0
all_failures="$logs/failures.txt"
: > "$all_failures"
for i in $(seq 1 "$runs"); do
  log="$logs/run-$i.log"
  t0=$(date +%s)
  # -p no:cacheprovider: runs do not reorder or skip each other through .pytest_cache
  # in the background and waited for, so a signal to this script is handled at once
  run_tests -p no:cacheprovider "$@" > "$log" 2>&1 &
  test_pid=$!
  wait "$test_pid"
  rc=$?
  test_pid=""
  dt=$(($(date +%s) - t0))
  # A node process of this tree that outlives its run is a leak, and it would share a ROS
  # domain with a later test: the run counts as failed, and the process is named and killed.
  leaked=$(pgrep -d, -f -- "$root/.venv/lib/wheelarm_" || true)
  leak_ids=""
  if [ -n "$leaked" ]; then
    leak_ids=$(ps -o args= -p "$leaked" | awk '{ n = split($2, p, "/"); print "leaked process: " p[n] }' | sort -u)
    kill ${leaked//,/ } 2>/dev/null
    [ "$rc" -eq 0 ] && rc=1
  fi
  # pytest's short summary (-ra in pytest.ini): "FAILED test/x.py::name - reason", "ERROR ..."
  ids=$(grep -E '^(FAILED|ERROR) ' "$log" | sed -E 's/^(FAILED|ERROR) //; s/ - .*$//' | sort -u)
  [ -n "$leak_ids" ] && ids=$(printf '%s\n%s' "$ids" "$leak_ids" | sed '/^$/d')
  counts=$(grep -E '^=* ?([0-9]+ (passed|failed|errors?|skipped|deselected|xfailed|xpassed)|no tests ran)' "$log" \
    | tail -n 1 | sed -E 's/^=+ //; s/ =+$//')
  if [ "$rc" -ne 0 ]; then
    failed_runs=$((failed_runs + 1))
    [ -n "$ids" ] && printf '%s\n' "$ids" >> "$all_failures"
  fi
  line="run $i/$runs: rc=$rc, ${dt}s, ${counts:-no pytest summary}"
  if [ -n "$ids" ]; then
    line="$line; failed: $(printf '%s' "$ids" | tr '\n' ' ')"
  elif [ "$rc" -ne 0 ]; then
    # failed before or outside pytest (set-up, ruff, a crash): show where
    line="$line; last output: $(tail -n 3 "$log" | tr '\n' ' ' | cut -c1-300)"
  fi
  echo "$line"
done

echo "total: $failed_runs of $runs run(s) failed (load $load)"
if [ -s "$all_failures" ]; then
  echo "failures per test (runs):"
  sort "$all_failures" | uniq -c | sort -rn | sed -E 's/^ *([0-9]+) /  \1  /'
fi
[ -n "$keep" ] && echo "logs: $logs"
[ "$failed_runs" -eq 0 ]
