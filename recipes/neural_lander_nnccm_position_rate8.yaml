# The Neural Lander NN-CCM baseline pushed to the rate the paper's Table 2 figure needs (issue 14):
# neural_lander_nnccm_position_rate2 (lambda 2, tracking 0.0356) continued at lambda 4 (0.0139) and then 8
# (0.0081; the paper's NN-CCM: 0.008). It is a measurement, not a certified controller: at lambda 8
# the CCM condition fails at every sample and the RCCM verifier finds no tube at any budget, so it
# is verified lightly (200,000 samples, a 2,000-start falsifier) and says so.
#   .venv/bin/tubeplan train --recipe recipes/neural_lander_nnccm_position_rate8.yaml
system: neural_lander
model: models/neural_lander_nnccm_position_rate8.safetensors
description: >-
  Neural Lander NN-CCM at lambda 4 then 8, starting from models/neural_lander_nnccm_position_rate2.safetensors
  (made by recipes/neural_lander_nnccm_position_rate2.yaml; train that first). No certificate: Table 2's rate.
stages:
  - name: lambda-4
    method: nnccm
    init_from: models/neural_lander_nnccm_position_rate2.safetensors
    lam: 4.0
    samples: 65536
    epochs: 8
    lr: 0.0003
    lr_schedule: cosine
    verify: {samples: 100000, falsifier_starts: 1000, falsifier_iters: 50}
  - name: lambda-8
    method: nnccm
    lam: 8.0
    samples: 65536
    epochs: 8
    lr: 0.0003
    lr_schedule: cosine
    verify: {samples: 200000, falsifier_starts: 2000, falsifier_iters: 50}
