# PVTOL NN-RCCM-P, z = positions and inputs: the planner's default model.
#   .venv/bin/tubeplan train --recipe recipes/pvtol_nnrccm_position_input.yaml
system: pvtol
model: models/pvtol_nnrccm_position_input.safetensors
description: >-
  PVTOL NN-RCCM-P (positions and inputs): two eigen stages and three tail stages, the first
  starting from models/pvtol_nnccm_position.safetensors (made by recipes/pvtol_nnccm_position.yaml; train that first).
stages:
  # Start from the NN-CCM model, whose metric already contracts robustly, and shape it with the
  # tube objective at a low learning rate and tube weight (Adam normalises the step, so the tube
  # term moves the networks at full speed whenever the hinges are quiet: a small weight and rate
  # keep the violation rate down). Half the training pairs are drawn state-anchored, for the
  # boundary of X.
  - name: eigen-1
    init_from: models/pvtol_nnccm_position.safetensors
    outputs: [position, input]
    epochs: 20
    tube_warmup_epochs: 3
    lr_schedule: cosine
    lr: 0.0003
    tube_weight: 0.02
    state_anchored_fraction: 0.5
    verify: {samples: 100000, falsifier_starts: 0}     # the train default of the time
  # Continue from stage 1 at a third of its rate.
  - name: eigen-2
    outputs: [position, input]
    epochs: 20
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    tube_weight: 0.02
    state_anchored_fraction: 0.5
    verify: {samples: 100000, falsifier_starts: 0}
  # The tail objective (the certified tube itself: mu_i and b_i averaged over the top 2% of each
  # batch, tail_fraction's default) from stage 2, whose networks already satisfy the conditions at
  # 99.9% of samples; lambda 0.5 (the default) + lam_margin 0.05.
  - name: tail-1
    outputs: [position, input]
    objective: tail
    epochs: 10
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    lam_margin: 0.05
    tube_weight: 0.2
    verify: {samples: 100000, falsifier_starts: 0}
  # Stage 3 once more, from its networks (the cosine schedule restarts).
  - name: tail-2
    outputs: [position, input]
    objective: tail
    epochs: 10
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    lam_margin: 0.05
    tube_weight: 0.2
    verify: {samples: 100000, falsifier_starts: 0}
  # The tail objective from stage 4, with half the training pairs state-anchored (x uniform in X,
  # x* around it) and tube weight 0.3.
  - name: tail-3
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
