# The two-link arm NN-CCM baseline (C4 is a soft penalty here: B(x) is the inverse inertia), also
# the starting point of recipes/two_link_arm_nnrccm_position.yaml.
#   .venv/bin/tubeplan train --recipe recipes/two_link_arm_nnccm_position.yaml
system: two_link_arm
model: models/two_link_arm_nnccm_position.safetensors
description: Two-link arm NN-CCM baseline (131,072 samples, 12 epochs, cosine decay); needs no other model.
stages:
  - name: nnccm
    method: nnccm
    samples: 131072
    epochs: 12
    lr_schedule: cosine
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
