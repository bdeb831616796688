# The Quadrotor NN-CCM baseline, also the starting point of recipes/quadrotor_nnrccm_p.yaml.
#   .venv/bin/tubeplan train --recipe recipes/quadrotor_nnccm.yaml
system: quadrotor
model: models/quadrotor_nnccm.safetensors
description: Quadrotor NN-CCM baseline (65,536 samples, 8 epochs); needs no other model.
stages:
  - name: nnccm
    method: nnccm
    samples: 65536
    epochs: 8
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
