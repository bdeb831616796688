# Neural Lander NN-RCCM-P (z = positions, outputs' default, as in the paper).
#   .venv/bin/tubeplan train --recipe recipes/neural_lander_nnrccm_position.yaml
system: neural_lander
model: models/neural_lander_nnrccm_position.safetensors
description: >-
  Neural Lander NN-RCCM-P (positions): an eigen stage and a tail stage, the first starting from
  models/neural_lander_nnccm_position.safetensors (made by recipes/neural_lander_nnccm_position.yaml; train that first).
stages:
  # Fine-tuned from the NN-CCM model at a low rate and tube weight, with mu trained.
  - name: eigen
    init_from: models/neural_lander_nnccm_position.safetensors
    samples: 65536
    epochs: 10
    tube_warmup_epochs: 3
    tube_weight: 0.02
    lr: 0.0003
    train_mu: true
    lr_schedule: cosine
    verify: {samples: 100000, falsifier_starts: 0}     # the train default of the time
  # The tail objective (the certified tube itself: mu_i and b_i averaged over the top 2% of each
  # batch, tail_fraction's default) from stage 1; lambda 0.5 + lam_margin 0.1 (the defaults).
  - name: tail
    samples: 65536
    objective: tail
    epochs: 8
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    tube_weight: 0.2
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
