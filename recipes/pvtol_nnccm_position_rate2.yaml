# The PVTOL NN-CCM baseline at the rate the paper's Table 2 figure needs (issue 14): pvtol_nnccm_position
# (lambda 0.5, tracking 0.151) continued at lambda 2 (0.0738; the paper's NN-CCM: 0.074). It is a
# measurement, not a certified controller: at lambda 2 the CCM condition fails at 83% of the
# samples and the RCCM verifier finds no tube at any budget, so it is verified lightly (200,000
# samples, a 2,000-start falsifier) and says so.
#   .venv/bin/tubeplan train --recipe recipes/pvtol_nnccm_position_rate2.yaml
system: pvtol
model: models/pvtol_nnccm_position_rate2.safetensors
description: >-
  PVTOL NN-CCM at lambda 2, one stage starting from models/pvtol_nnccm_position.safetensors (made by
  recipes/pvtol_nnccm_position.yaml; train that first). No certificate: Table 2's rate.
stages:
  - name: lambda-2
    method: nnccm
    init_from: models/pvtol_nnccm_position.safetensors
    lam: 2.0
    samples: 65536
    epochs: 8
    lr: 0.0003
    lr_schedule: cosine
    verify: {samples: 200000, falsifier_starts: 2000, falsifier_iters: 50}
