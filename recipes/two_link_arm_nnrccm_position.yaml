# Two-link arm NN-RCCM-P (z = positions, the joint angles; outputs' default), fine-tuned from the
# NN-CCM model at a low rate and tube weight, with mu trained.
#   .venv/bin/tubeplan train --recipe recipes/two_link_arm_nnrccm_position.yaml
system: two_link_arm
model: models/two_link_arm_nnrccm_position.safetensors
recommended: true
description: >-
  Two-link arm NN-RCCM-P (joint angles), one eigen stage starting from
  models/two_link_arm_nnccm_position.safetensors (made by recipes/two_link_arm_nnccm_position.yaml; train that first).
stages:
  - name: eigen
    init_from: models/two_link_arm_nnccm_position.safetensors
    samples: 65536
    epochs: 10
    tube_warmup_epochs: 3
    tube_weight: 0.02
    lr: 0.0003
    train_mu: true
    lr_schedule: cosine
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
