# The PVTOL NN-CCM baseline (C3M-style): contraction at rate 2 lambda without disturbance, C3, C4
# and W <= w_ub I; also the starting point of the PVTOL NN-RCCM-P recipes.
#   .venv/bin/tubeplan train --recipe recipes/pvtol_nnccm.yaml
system: pvtol
model: models/pvtol_nnccm.safetensors
description: >-
  PVTOL NN-CCM baseline, 15 epochs on 130,000 samples (the TrainConfig defaults); the start of
  recipes/pvtol_nnrccm_p.yaml, pvtol_nnrccm_p_position.yaml and pvtol_nnrccm_p_budget0.yaml.
stages:
  - name: nnccm
    method: nnccm
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
