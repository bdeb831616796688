#!/usr/bin/env bash
# Train a plannable PVTOL NN-RCCM-P model (z = positions and inputs) from nothing, on both cores:
# a 6-epoch NN-CCM start, 12 epochs of the eigen objective, two 10-epoch stages of the tail
# objective. Intermediate stages are checked on 10,000 samples; the last on the full 100,000.
# Usage: bash scripts/train_pvtol_from_scratch.sh [OUT]   (default models/pvtol_nnrccm_p_quick.safetensors)
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-models/pvtol_nnrccm_p_quick.safetensors}"
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-2}"
train=(.venv/bin/tubeplan train pvtol)
mkdir -p runs/pvtol_quick
start=$(date +%s)
stage() { echo "$1 done at $(( $(date +%s) - start )) s" >&2; }
"${train[@]}" --method nnccm --epochs 6 --verify-samples 10000 --out runs/pvtol_quick/nnccm.safetensors > runs/pvtol_quick/nnccm.log 2>&1
stage "NN-CCM start"
"${train[@]}" --config models/pvtol_quick_stage1.yaml --verify-samples 10000 --out runs/pvtol_quick/stage1.safetensors > runs/pvtol_quick/stage1.log 2>&1
stage "eigen stage"
"${train[@]}" --config models/pvtol_quick_stage2.yaml --verify-samples 10000 --out runs/pvtol_quick/stage2.safetensors > runs/pvtol_quick/stage2.log 2>&1
stage "tail stage 1"
"${train[@]}" --config models/pvtol_quick.yaml --out "$out" 2>/dev/null
stage "tail stage 2 (verified on 100,000 samples)"
