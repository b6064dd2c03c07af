#!/usr/bin/env bash
# Re-run the studies whose files docs/results/ holds, with the commands that
# docs/results/ROBUSTNESS.md lists (test/test_docs.py then holds the docs to them).
# About 15 minutes on 2 cores, and the MuJoCo study's (~10 min on 2 free cores). Arguments: none.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$root/scripts/setup.sh"
cd "$root"
export AMENT_PREFIX_PATH="$root/.venv"
w=".venv/bin/wheelarm"
r=docs/results
robust=config/controller_robust.yaml
$w compare --out $r --force > /dev/null
$w robustness --n 1000 --mismatch 0.1 --levels 0,0.02,0.05,0.2 --workers 2 --out $r --force > /dev/null
$w robustness --controller $robust --n 1000 --mismatch 0.1 --levels 0,0.02,0.05,0.2 --seed 0 \
  --workers 2 --out $r/robust --force > /dev/null
$w robustness --controller $robust --n 1000 --mismatch 0.1 --levels 0.2 --seed 1 --workers 2 \
  --out $r/robust/seed1 --force > /dev/null
$w robustness --controller $robust --n 1000 --mismatch 0.1 --seed 2 --workers 2 \
  --out $r/robust/seed2 --force > /dev/null
$w roa --out $r --force --json > $r/roa.json.new && mv $r/roa.json.new $r/roa.json
$w limits --controller config/controller.yaml --compare $robust --out $r --force > /dev/null
$w stability --json > $r/stability.json.new && mv $r/stability.json.new $r/stability.json
for design in "" robust; do
  out=$r${design:+/$design}
  tmp=$(mktemp -d)
  # simulate exits with its verdict's code (0 only upright); the verdict is in the JSON
  $w simulate --q3-0 -120 ${design:+--controller $robust} --out "$tmp" --json \
    > "$out/simulate.json" || [ $? -le 6 ]
  rm -rf "$tmp"
done
$w sweep --json > $r/sweep.json.new && mv $r/sweep.json.new $r/sweep.json
# the randomised physics on the full MuJoCo robot from four wheels (docs/MUJOCO.md),
# seed 22 (nothing was tuned on it); the paper's design first, drawn beside the robust one
mj=$r/mujoco
$w robustness --physics mujoco --controller config/controller.yaml --n 400 --mismatch 0.1 \
  --seed 22 --starts-step 5 --workers 2 --out $mj/paper --force > /dev/null
$w robustness --physics mujoco --controller $robust --n 400 --mismatch 0.1 --seed 22 \
  --starts-step 5 --workers 2 --beside $mj/paper/mj_robustness.json --out $mj --force > /dev/null
echo "regen_results: done; git diff --stat docs/results shows what moved" >&2
