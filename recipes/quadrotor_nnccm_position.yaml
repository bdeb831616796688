# The Quadrotor NN-CCM baseline, also the starting point of recipes/quadrotor_nnrccm_position.yaml.
#   .venv/bin/tubeplan train --recipe recipes/quadrotor_nnccm_position.yaml
system: quadrotor
model: models/quadrotor_nnccm_position.safetensors
description: Quadrotor NN-CCM baseline (65,536 samples, 8 epochs); needs no other model.
stages:
  - name: nnccm
    method: nnccm
    samples: 65536
    epochs: 8
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
