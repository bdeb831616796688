# The positions-only NN-RCCM-P design (the paper's z = positions) with a budget-0 tube:
# models/pvtol_nnrccm_position.safetensors fine-tuned by counterexample-guided training (the
# falsifier's end points on lambda_max(Q), on mu and on the position b join a replay buffer every
# epoch; half the training pairs on faces and corners; the Q hinge weighted 1000), then once more
# with the falsifier at 4,096 starts x 30 steps, which the full verifier's 10,000 x 50 needed.
#   .venv/bin/tubeplan train --recipe recipes/pvtol_nnrccm_position_cegis.yaml
system: pvtol
model: models/pvtol_nnrccm_position_cegis.safetensors
description: PVTOL NN-RCCM-P, positions only, with a budget-0 tube; starts from models/pvtol_nnrccm_position.safetensors (recipes/pvtol_nnrccm_position.yaml).
stages:
  - name: cegis
    init_from: models/pvtol_nnrccm_position.safetensors
    outputs: [position]
    objective: tail
    epochs: 20
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    lr_final: 0.000005
    lam_margin: 0.1
    margin: 0.05
    tube_weight: 0.3
    state_anchored_fraction: 0.3
    boundary_fraction: 0.5
    falsifier_starts: 2048
    falsifier_tail_starts: 256
    falsifier_iters: 20
    replay_size: 40000
    q_weight: 1000.0
    verify: {samples: 200000, falsifier_starts: 2000, falsifier_iters: 30}
  - name: cegis-strong
    outputs: [position]
    objective: tail
    epochs: 10
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.00003
    lr_final: 0.000003
    lam_margin: 0.1
    margin: 0.05
    tube_weight: 0.3
    state_anchored_fraction: 0.3
    boundary_fraction: 0.5
    falsifier_starts: 4096
    falsifier_tail_starts: 256
    falsifier_iters: 30
    replay_size: 40000
    q_weight: 1000.0
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
