# Neural Lander NN-RCCM-P (z = positions), the shipped neural_lander_nnrccm_position fine-tuned further with
# the tail objective at a growing tube weight (issue 14, Table 2): higher gains, a smaller statistical
# position tube (0.030 against 0.082 at 1%) and the paper's tracking error (0.0070 against 0.0184),
# at the price of more face samples where Q is indefinite (no budget-0 tube, as before).
#   .venv/bin/tubeplan train --recipe recipes/neural_lander_nnrccm_position_tail.yaml
system: neural_lander
model: models/neural_lander_nnrccm_position_tail.safetensors
description: >-
  Neural Lander NN-RCCM-P (positions), two tail stages starting from
  models/neural_lander_nnrccm_position.safetensors (made by recipes/neural_lander_nnrccm_position.yaml; train that first).
stages:
  # The tail objective as in neural_lander_nnrccm_position's stage 2, at five times the tube weight.
  - name: tail-2
    init_from: models/neural_lander_nnrccm_position.safetensors
    samples: 65536
    objective: tail
    epochs: 10
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    tube_weight: 1.0
    verify: {samples: 100000, falsifier_starts: 0}
  # Four times that again.
  - name: tail-3
    samples: 65536
    objective: tail
    epochs: 12
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    tube_weight: 4.0
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
