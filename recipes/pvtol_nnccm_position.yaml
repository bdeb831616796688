# The PVTOL NN-CCM baseline (C3M-style): contraction at rate 2 lambda without disturbance, C3, C4
# and W <= w_ub I; also the starting point of the PVTOL NN-RCCM-P recipes.
#   .venv/bin/tubeplan train --recipe recipes/pvtol_nnccm_position.yaml
system: pvtol
model: models/pvtol_nnccm_position.safetensors
description: >-
  PVTOL NN-CCM baseline, 15 epochs on 130,000 samples (the TrainConfig defaults); the start of
  recipes/pvtol_nnrccm_position_input.yaml, pvtol_nnrccm_position.yaml and pvtol_nnrccm_position_input_cegis.yaml.
stages:
  - name: nnccm
    method: nnccm
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
