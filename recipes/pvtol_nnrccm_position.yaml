# PVTOL NN-RCCM-P, z = positions alone (the paper's NN-RCCM-P): the chain of
# recipes/pvtol_nnrccm_position_input.yaml with z = positions (outputs' default) and four stages.
#   .venv/bin/tubeplan train --recipe recipes/pvtol_nnrccm_position.yaml
system: pvtol
model: models/pvtol_nnrccm_position.safetensors
description: >-
  PVTOL NN-RCCM-P, positions alone: two eigen stages and two tail stages, the first starting from
  models/pvtol_nnccm_position.safetensors (made by recipes/pvtol_nnccm_position.yaml; train that first).
stages:
  # Start from the NN-CCM model and shape it with the tube objective at a low learning rate and
  # tube weight; half the training pairs drawn state-anchored, for the boundary of X.
  - name: eigen-1
    init_from: models/pvtol_nnccm_position.safetensors
    epochs: 20
    tube_warmup_epochs: 3
    lr_schedule: cosine
    lr: 0.0003
    tube_weight: 0.02
    state_anchored_fraction: 0.5
    verify: {samples: 100000, falsifier_starts: 0}     # the train default of the time
  # Continue from stage 1 at a third of its rate.
  - name: eigen-2
    epochs: 20
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    tube_weight: 0.02
    state_anchored_fraction: 0.5
    verify: {samples: 100000, falsifier_starts: 0}
  # The tail objective from stage 2 (lambda 0.5 + lam_margin 0.1, tail_fraction 0.02: the defaults).
  - name: tail-1
    objective: tail
    epochs: 10
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    tube_weight: 0.2
    verify: {samples: 100000, falsifier_starts: 0}
  # Stage 3 once more, from its networks.
  - name: tail-2
    objective: tail
    epochs: 10
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    tube_weight: 0.2
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
