# Quadrotor NN-RCCM-P (z = positions, the paper's design) trained at contraction rate 2 (issue 14,
# Table 2): the paper's 0.032 needs about three times the feedback gain of the lambda 0.5 model
# (experiments/table2_measurements.py quadrotor-lqr). The certificate's rate is chosen after training
# (0.8 on the selection set).
#   .venv/bin/tubeplan train --recipe recipes/quadrotor_nnrccm_position_rate2.yaml
system: quadrotor
model: models/quadrotor_nnrccm_position_rate2.safetensors
description: >-
  Quadrotor NN-RCCM-P at lambda 2, one eigen stage starting from models/quadrotor_nnrccm_position.safetensors
  (made by recipes/quadrotor_nnrccm_position.yaml; train that first).
stages:
  - name: eigen-fast
    init_from: models/quadrotor_nnrccm_position.safetensors
    lam: 2.0
    samples: 65536
    epochs: 8
    tube_warmup_epochs: 0
    tube_weight: 0.02
    lr: 0.0003
    lam_margin: 0.0
    train_mu: true
    lr_schedule: cosine
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
