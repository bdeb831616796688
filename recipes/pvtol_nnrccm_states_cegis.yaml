# PVTOL NN-RCCM-P with weighted state rows: models/pvtol_nnrccm_position_input_cegis.safetensors fine-tuned so
# that the tubes of the states the planner constrains (vx, vz, phidot) shrink beside the position and
# input tubes: z = [positions; inputs; 0.5 vx; 0.67 vz; 0.64 phidot], counterexample-guided (the
# falsifier's end points on lambda_max(Q), on mu and on each output's b join a replay buffer every
# epoch), the tail objective over the top 1-2% of each batch, the Q hinge weighted 1000; the last
# two stages raise the falsifier to 4,096 and 8,192 starts x 30 steps per epoch (and the Q margin
# to 0.08), which the full verifier's 10,000 x 50 needed: after stage 4 it still found 3 points.
#   .venv/bin/tubeplan train --recipe recipes/pvtol_nnrccm_states_cegis.yaml
system: pvtol
model: models/pvtol_nnrccm_states_cegis.safetensors
description: PVTOL NN-RCCM-P with weighted state rows; starts from models/pvtol_nnrccm_position_input_cegis.safetensors (recipes/pvtol_nnrccm_position_input_cegis.yaml).
stages:
  - name: state-rows
    init_from: models/pvtol_nnrccm_position_input_cegis.safetensors
    outputs: [position, input, vz, phidot]
    objective: tail
    epochs: 20
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0003
    lr_final: 0.00001
    lam_margin: 0.05
    margin: 0.05
    tube_weight: 1.0
    state_anchored_fraction: 0.3
    boundary_fraction: 0.5
    falsifier_starts: 2048
    falsifier_iters: 20
    replay_size: 40000
    q_weight: 1000.0
    verify: {samples: 200000, falsifier_starts: 2000, falsifier_iters: 30}
  - name: weighted
    outputs: [position, input, vx, vz, phidot]
    output_weights: {vx: 0.5, vz: 0.67, phidot: 0.64}
    objective: tail
    epochs: 25
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0002
    lr_final: 0.00001
    lam_margin: 0.05
    margin: 0.05
    tube_weight: 1.0
    tail_fraction: 0.01
    state_anchored_fraction: 0.3
    boundary_fraction: 0.5
    falsifier_starts: 2048
    falsifier_tail_starts: 256
    falsifier_iters: 20
    replay_size: 40000
    q_weight: 1000.0
    verify: {samples: 200000, falsifier_starts: 2000, falsifier_iters: 30}
  - name: lower-rate
    outputs: [position, input, vx, vz, phidot]
    output_weights: {phidot: 0.64, vx: 0.5, vz: 0.67}
    objective: tail
    epochs: 30
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    lr_final: 5.0e-06
    lam_margin: 0.05
    margin: 0.05
    tube_weight: 1.0
    tail_fraction: 0.01
    state_anchored_fraction: 0.3
    boundary_fraction: 0.5
    falsifier_starts: 2048
    falsifier_tail_starts: 256
    falsifier_iters: 20
    replay_size: 40000
    q_weight: 1000.0
    verify: {samples: 200000, falsifier_starts: 2000, falsifier_iters: 30}
  - name: strong-falsifier
    outputs: [position, input, vx, vz, phidot]
    output_weights: {phidot: 0.64, vx: 0.5, vz: 0.67}
    objective: tail
    epochs: 12
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 3.0e-05
    lr_final: 3.0e-06
    lam_margin: 0.05
    margin: 0.05
    tube_weight: 0.3
    tail_fraction: 0.01
    state_anchored_fraction: 0.3
    boundary_fraction: 0.5
    falsifier_starts: 4096
    falsifier_tail_starts: 256
    falsifier_iters: 30
    replay_size: 40000
    q_weight: 1000.0
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
  - name: stronger-falsifier
    outputs: [position, input, vx, vz, phidot]
    output_weights: {phidot: 0.64, vx: 0.5, vz: 0.67}
    objective: tail
    epochs: 8
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 3.0e-05
    lr_final: 3.0e-06
    lam_margin: 0.05
    margin: 0.08
    tube_weight: 0.3
    tail_fraction: 0.01
    state_anchored_fraction: 0.3
    boundary_fraction: 0.5
    falsifier_starts: 8192
    falsifier_tail_starts: 256
    falsifier_iters: 30
    replay_size: 40000
    q_weight: 1000.0
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
