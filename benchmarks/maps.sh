#!/usr/bin/env bash
# The map-scale planning benchmarks (this machine, --jobs 2, default planner settings):
#   1. 20 generated 90 m mazes (3..5 m corridors) at sigma 0.2 with the default model, flown in closed loop;
#   2. the same mazes at sigma 1 with the budget-0 model pvtol_nnrccm_states_xcert;
#   3. planning time against route duration: 25 mazes of 12, 20, 35, 55 and 90 m;
#   4. the five small families at sigma 1 now and, with BEFORE=<a checkout of an older commit> and
#      BEFORE_PYTHON=<a python with the dependencies but without tubeplan installed>, then
#      (an editable install of this checkout would shadow BEFORE on the path).
# Each prints its table and writes its rows as JSON under OUT (default runs/bench).
#   bash benchmarks/maps.sh            (FAMILIES_ONLY=1: step 4 alone)
set -uo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
out=${OUT:-runs/bench}
mkdir -p "$out"
tubeplan=.venv/bin/tubeplan
[ -n "${FAMILIES_ONLY:-}" ] || {
$tubeplan benchmark plan --family maze --count 20 --sigma 0.2 --jobs 2 --closed-loop-runs 1 \
  --out "$out/maze_s02.json" | tee "$out/maze_s02.log"
$tubeplan benchmark plan --family maze --count 20 --sigma 1 --jobs 2 --closed-loop-runs 0 \
  --model models/pvtol_nnrccm_states_xcert.safetensors --out "$out/maze_s1.json" | tee "$out/maze_s1.log"
$tubeplan benchmark plan --family maze --count 25 --sigma 0.2 --jobs 2 --closed-loop-runs 0 \
  --size 12 20 35 55 90 --seed 3 --out "$out/maze_sizes.json" | tee "$out/maze_sizes.log"
}
for family in forest gap corridor slalom window; do
  echo "== $family now"
  $tubeplan benchmark plan --family "$family" --count 20 --sigma 1 --jobs 2 --closed-loop-runs 0 \
    --model models/pvtol_nnrccm_position_input.safetensors
  if [ -n "${BEFORE:-}" ] && [ -d "$BEFORE/tubeplan" ]; then
    echo "== $family before ($(git -C "$BEFORE" rev-parse --short HEAD))"
    (cd "$BEFORE" && PYTHONPATH="$BEFORE" "${BEFORE_PYTHON:?a python without tubeplan installed}" -m tubeplan benchmark plan --family "$family" --count 20 --sigma 1 \
      --jobs 2 --closed-loop-runs 0 --model models/pvtol_nnrccm_position_input.safetensors)
  fi
done | tee "$out/families.log"
