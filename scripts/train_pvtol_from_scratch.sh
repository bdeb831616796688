#!/usr/bin/env bash
# Train a plannable PVTOL NN-RCCM-P model (z = positions and inputs) from nothing, on both cores:
# the stages of recipes/pvtol_nnrccm_position_input_short.yaml (a 6-epoch NN-CCM start, 12 epochs of the eigen
# objective, two 10-epoch stages of the tail objective). Intermediate stages are checked on 10,000
# samples; the last on 10^6 samples and the falsifier. Extra arguments go to `tubeplan train`
# (e.g. --resume).
# Usage: bash scripts/train_pvtol_from_scratch.sh [OUT]   (default models/pvtol_nnrccm_position_input_short.safetensors)
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-models/pvtol_nnrccm_position_input_short.safetensors}"
OMP_NUM_THREADS="${OMP_NUM_THREADS:-2}" exec .venv/bin/tubeplan train --recipe recipes/pvtol_nnrccm_position_input_short.yaml --out "$out" "${@:2}"
