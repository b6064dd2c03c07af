#!/usr/bin/env bash
# Decode a bag's /robot_markers and /controller/state with Foxglove's own npm parsers
# (@mcap/core, @foxglove/rosmsg, @foxglove/rosmsg2-serialization; versions pinned in
# scripts/foxglove_npm_check/package.json). Needs node and npm; the first run installs
# the packages into scripts/foxglove_npm_check/node_modules (network needed once).
# Usage: bash scripts/foxglove_npm_check.sh BAG.mcap [TOPIC ...]
set -euo pipefail
dir=$(cd "$(dirname "${BASH_SOURCE[0]}")/foxglove_npm_check" && pwd)
if [ $# -lt 1 ]; then echo "usage: $0 BAG.mcap [TOPIC ...]" >&2; exit 2; fi
if [ ! -d "$dir/node_modules/@mcap/core" ] || [ ! -d "$dir/node_modules/@foxglove/rosmsg" ] \
   || [ ! -d "$dir/node_modules/@foxglove/rosmsg2-serialization" ]; then
  if [ -f "$dir/package-lock.json" ]; then
    npm ci --prefix "$dir" --silent --no-audit --no-fund >&2
  else
    npm install --prefix "$dir" --silent --no-audit --no-fund >&2
  fi
fi
exec node "$dir/check.mjs" "$@"
