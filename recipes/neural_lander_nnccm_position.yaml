# The Neural Lander NN-CCM baseline, also the starting point of recipes/neural_lander_nnrccm_position.yaml.
#   .venv/bin/tubeplan train --recipe recipes/neural_lander_nnccm_position.yaml
system: neural_lander
model: models/neural_lander_nnccm_position.safetensors
description: Neural Lander NN-CCM baseline (65,536 samples, 8 epochs); needs no other model.
stages:
  - name: nnccm
    method: nnccm
    samples: 65536
    epochs: 8
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
