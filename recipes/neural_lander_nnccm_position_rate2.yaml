# Neural Lander NN-CCM at contraction rate lambda = 2 (the CCM condition at 2 lambda = 4), fine-tuned
# from the shipped NN-CCM baseline (lambda 0.5) (issue 14, Table 2): a faster contraction is what
# lowers the tracking error of an NN-CCM controller (0.0356 against 0.0857), at the price of the CCM
# condition failing at 1.1% of its samples (so no finite CCM tube).
#   .venv/bin/tubeplan train --recipe recipes/neural_lander_nnccm_position_rate2.yaml
system: neural_lander
model: models/neural_lander_nnccm_position_rate2.safetensors
description: >-
  Neural Lander NN-CCM at lambda 2, one stage starting from models/neural_lander_nnccm_position.safetensors
  (made by recipes/neural_lander_nnccm_position.yaml; train that first).
stages:
  - name: nnccm-fast
    method: nnccm
    init_from: models/neural_lander_nnccm_position.safetensors
    lam: 2.0
    samples: 65536
    epochs: 8
    lr: 0.0003
    lr_schedule: cosine
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
