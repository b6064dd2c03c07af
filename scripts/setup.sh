#!/usr/bin/env bash
# Set up wheelarm on a machine without apt ROS: venv, pinned ROS 2 Jazzy wheels,
# the workspace built with colcon into the venv prefix. Idempotent: a second run
# checks two hashes and returns. Writes nothing outside the project tree.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv="$root/.venv"
req="$root/requirements/requirements.txt"
lock="$root/requirements/constraints.txt"

log() { printf 'setup: %s\n' "$*" >&2; }

# One set-up at a time (tests and people may run it concurrently).
mkdir -p "$root/log"
exec 9>"$root/log/.setup.lock"
flock 9

if [ ! -x "$venv/bin/python" ]; then
  log "creating $venv"
  python3 -m venv "$venv"
fi

want_deps=$(cat "$req" "$lock" | sha256sum | cut -d' ' -f1)
if [ "$(cat "$venv/.wheelarm-deps" 2>/dev/null)" != "$want_deps" ]; then
  log "installing pinned wheels (requirements/requirements.txt)"
  # (the machine's pip config names local wheel folders that may not exist: drop that noise)
  "$venv/bin/python" -m pip install -q --disable-pip-version-check -r "$req" -c "$lock" 2>&1 \
    | { grep -v "^WARNING: Location 'file:" || true; } >&2
  "$venv/bin/python" "$root/scripts/fix_cmake_paths.py"
  echo "$want_deps" > "$venv/.wheelarm-deps"
  rm -f "$venv/.wheelarm-build"
fi

# The venv prefix is the ament prefix: wheelarm_msgs' libraries land in .venv/lib,
# which the wheels' bootstrapper puts on LD_LIBRARY_PATH, so no `source` is needed.
want_build=$(cd "$root" && find src -type f ! -path '*/__pycache__/*' ! -name '*.pyc' -print0 \
  | sort -z | xargs -0 sha256sum | sha256sum | cut -d' ' -f1)
if [ "$(cat "$venv/.wheelarm-build" 2>/dev/null)" != "$want_build" ]; then
  log "building the workspace with colcon (into $venv)"
  (
    cd "$root"
    export VIRTUAL_ENV="$venv" PATH="$venv/bin:$PATH"
    export AMENT_PREFIX_PATH="$venv" CMAKE_PREFIX_PATH="$venv"
    colcon --log-base "$root/log" build --merge-install --symlink-install \
      --base-paths src --build-base "$root/build" --install-base "$venv" \
      --event-handlers console_cohesion- summary- \
      --cmake-args -DPython3_EXECUTABLE="$venv/bin/python" -DBUILD_TESTING=OFF \
      > "$root/log/colcon-build.txt" 2>&1 || { cat "$root/log/colcon-build.txt" >&2; exit 1; }
  )
  # --symlink-install leaves the Python packages in build/<pkg> (linked to src/), which
  # colcon's setup.bash would put on PYTHONPATH; a .pth does it for the venv instead.
  site=$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
  for pkg in "$root"/src/*/setup.py; do
    printf '%s\n' "$root/build/$(basename "$(dirname "$pkg")")"
  done > "$site/wheelarm_workspace.pth"
  # the wheelarm command on the venv's PATH too (ros2 run finds it in lib/wheelarm_tools)
  ln -sf "$venv/lib/wheelarm_tools/wheelarm" "$venv/bin/wheelarm"
  echo "$want_build" > "$venv/.wheelarm-build"
fi

# Console scripts that moved to wheelarm_tools: a build from before the move left them
# behind in lib/<old package>/, where they fail on start (colcon never removes them).
rm -f "$venv/lib/wheelarm_control/wheelarm" "$venv/lib/wheelarm_bag/report" \
  "$venv/lib/wheelarm_bag/demo"
