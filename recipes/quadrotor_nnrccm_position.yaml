# Quadrotor NN-RCCM-P (z = positions, outputs' default, as in the paper), fine-tuned from the
# NN-CCM model at a low rate and tube weight, with mu trained; C1 and C3 at lambda itself
# (lam_margin 0), the rate the NN-CCM metric was trained for (C3 at 2 lambda = 1.2 fails at 96%
# of its samples).
#   .venv/bin/tubeplan train --recipe recipes/quadrotor_nnrccm_position.yaml
system: quadrotor
model: models/quadrotor_nnrccm_position.safetensors
description: >-
  Quadrotor NN-RCCM-P (positions), one eigen stage starting from models/quadrotor_nnccm_position.safetensors
  (made by recipes/quadrotor_nnccm_position.yaml; train that first).
stages:
  - name: eigen
    init_from: models/quadrotor_nnccm_position.safetensors
    samples: 65536
    epochs: 8
    tube_warmup_epochs: 2
    tube_weight: 0.02
    lr: 0.0003
    lam_margin: 0.0
    train_mu: true
    lr_schedule: cosine
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
