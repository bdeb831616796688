# Neural Lander NN-RCCM-P (z = positions) on the corrected sets (tubeplan/systems/sets.py: a_z in
# [g - 3, g + 9], so that the hover input lies in U and the conditions are checked for the nominal
# inputs the references use), fine-tuned from neural_lander_nnrccm_position_tail (the paper's sets).
#   .venv/bin/tubeplan train --recipe recipes/neural_lander_nnrccm_position_corrected.yaml
system: neural_lander
model: models/neural_lander_nnrccm_position_corrected.safetensors
recommended: true
description: >-
  Neural Lander NN-RCCM-P (positions) on the corrected sets, one tail stage starting from
  models/neural_lander_nnrccm_position_tail.safetensors (made by recipes/neural_lander_nnrccm_position_tail.yaml; train that first).
stages:
  - name: tail-corrected
    init_from: models/neural_lander_nnrccm_position_tail.safetensors
    sets: corrected
    samples: 65536
    objective: tail
    epochs: 4
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    tube_weight: 4.0
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
