# PVTOL NN-RCCM-P (z = positions and inputs) from nothing in about 10 minutes on both cores
# (OMP_NUM_THREADS=2): a 6-epoch NN-CCM start, 12 epochs of the eigen objective, two 10-epoch
# stages of the tail objective. Intermediate stages are checked on 10,000 samples.
#   .venv/bin/tubeplan train --recipe recipes/pvtol_nnrccm_position_input_short.yaml
#   (or bash scripts/train_pvtol_from_scratch.sh [OUT], which runs this recipe)
system: pvtol
model: models/pvtol_nnrccm_position_input_short.safetensors
description: >-
  PVTOL NN-RCCM-P (positions and inputs) trained from nothing on a short chain: the design of
  recipes/pvtol_nnrccm_position_input.yaml with its own 6-epoch NN-CCM start; needs no other model.
stages:
  - name: nnccm-start
    method: nnccm
    epochs: 6
    verify: {samples: 10000, falsifier_starts: 0}
  # The eigen objective, 12 epochs: eigen-1 of recipes/pvtol_nnrccm_position_input.yaml, but shorter.
  - name: eigen
    outputs: [position, input]
    epochs: 12
    tube_warmup_epochs: 2
    lr_schedule: cosine
    lr: 0.0003
    tube_weight: 0.02
    state_anchored_fraction: 0.5
    verify: {samples: 10000, falsifier_starts: 0}
  # The tail objective, with the settings of tail-1 of recipes/pvtol_nnrccm_position_input.yaml.
  - name: tail-1
    outputs: [position, input]
    objective: tail
    epochs: 10
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    lam_margin: 0.05
    tube_weight: 0.2
    verify: {samples: 10000, falsifier_starts: 0}
  # The tail objective, with the settings of tail-3 of recipes/pvtol_nnrccm_position_input.yaml; verified in full.
  - name: tail-2
    outputs: [position, input]
    objective: tail
    epochs: 10
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    lam_margin: 0.05
    tube_weight: 0.3
    state_anchored_fraction: 0.5
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
