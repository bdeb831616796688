# PVTOL NN-RCCM-P, counterexample-guided (budget 0): the whole pvtol_nnrccm_position_input chain (stages 1-5,
# as recipes/pvtol_nnrccm_position_input.yaml), then four stages of counterexample-guided fine-tuning (issue 12).
#   .venv/bin/tubeplan train --recipe recipes/pvtol_nnrccm_position_input_cegis.yaml
system: pvtol
model: models/pvtol_nnrccm_position_input_cegis.safetensors
description: >-
  PVTOL NN-RCCM-P with a budget-0 tube: the five stages of recipes/pvtol_nnrccm_position_input.yaml, the first
  starting from models/pvtol_nnccm_position.safetensors (made by recipes/pvtol_nnccm_position.yaml; train that
  first), then four counterexample-guided tail stages (cegis-1 to cegis-4).
stages:
  # Start from the NN-CCM model, whose metric already contracts robustly, and shape it with the
  # tube objective at a low learning rate and tube weight (Adam normalises the step, so the tube
  # term moves the networks at full speed whenever the hinges are quiet: a small weight and rate
  # keep the violation rate down). Half the training pairs are drawn state-anchored, for the
  # boundary of X.
  - name: eigen-1
    init_from: models/pvtol_nnccm_position.safetensors
    outputs: [position, input]
    epochs: 20
    tube_warmup_epochs: 3
    lr_schedule: cosine
    lr: 0.0003
    tube_weight: 0.02
    state_anchored_fraction: 0.5
    verify: {samples: 100000, falsifier_starts: 0}     # the train default of the time
  # Continue from stage 1 at a third of its rate.
  - name: eigen-2
    outputs: [position, input]
    epochs: 20
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    tube_weight: 0.02
    state_anchored_fraction: 0.5
    verify: {samples: 100000, falsifier_starts: 0}
  # The tail objective (the certified tube itself: mu_i and b_i averaged over the top 2% of each
  # batch, tail_fraction's default) from stage 2, whose networks already satisfy the conditions at
  # 99.9% of samples; lambda 0.5 (the default) + lam_margin 0.05.
  - name: tail-1
    outputs: [position, input]
    objective: tail
    epochs: 10
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    lam_margin: 0.05
    tube_weight: 0.2
    verify: {samples: 100000, falsifier_starts: 0}
  # Stage 3 once more, from its networks (the cosine schedule restarts).
  - name: tail-2
    outputs: [position, input]
    objective: tail
    epochs: 10
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    lam_margin: 0.05
    tube_weight: 0.2
    verify: {samples: 100000, falsifier_starts: 0}
  # The tail objective from stage 4 (the model shipped as models/pvtol_nnrccm_position_input.safetensors,
  # verified in full as the CEGIS stages' start), with half the training pairs state-anchored (x uniform in X,
  # x* around it) and tube weight 0.3.
  - name: tail-3
    outputs: [position, input]
    objective: tail
    epochs: 10
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    lam_margin: 0.05
    tube_weight: 0.3
    state_anchored_fraction: 0.5
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
  # Counterexample-guided fine-tuning, stage 1: the falsifier's end points (256 starts x 15 steps,
  # falsifier_iters' default, per epoch) replayed (replay_size's default, 20,000), half of the
  # fixed set face-heavy, the tail objective with its Q hinge weighted 30. Each CEGIS stage was
  # verified in full (10^6 samples and the falsifier) before the next.
  - name: cegis-1
    outputs: [position, input]
    objective: tail
    epochs: 20
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.00003
    lr_final: 0.000003
    lam_margin: 0.05
    margin: 0.02
    tube_weight: 0.3
    state_anchored_fraction: 0.3
    boundary_fraction: 0.5
    falsifier_starts: 256
    q_weight: 30.0
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
  # From stage 1, a stronger falsifier every epoch (1,024 starts x 25 steps), a heavier Q hinge
  # with a larger margin.
  - name: cegis-2
    outputs: [position, input]
    objective: tail
    epochs: 30
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.00003
    lr_final: 0.000003
    lam_margin: 0.05
    margin: 0.03
    tube_weight: 0.3
    state_anchored_fraction: 0.3
    boundary_fraction: 0.5
    falsifier_starts: 1024
    falsifier_iters: 25
    replay_size: 30000
    q_weight: 100.0
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
  # From stage 2, the falsifier at 2,048 starts x 30 steps every epoch and the Q hinge weighted 300.
  - name: cegis-3
    outputs: [position, input]
    objective: tail
    epochs: 25
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.00003
    lr_final: 0.000003
    lam_margin: 0.05
    margin: 0.03
    tube_weight: 0.3
    state_anchored_fraction: 0.3
    boundary_fraction: 0.5
    falsifier_starts: 2048
    falsifier_iters: 30
    replay_size: 40000
    q_weight: 300.0
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
  # From stage 3, the falsifier at 4,096 starts x 30 steps every epoch, the Q hinge weighted 1000
  # with a margin of 0.05. Verified in full; the budget-0 tubes are recorded where the verifier
  # finds them (the shipped file was re-verified with `tubeplan verify --record --budget 0`).
  - name: cegis-4
    outputs: [position, input]
    objective: tail
    epochs: 25
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.00003
    lr_final: 0.000003
    lam_margin: 0.05
    margin: 0.05
    tube_weight: 0.3
    state_anchored_fraction: 0.3
    boundary_fraction: 0.5
    falsifier_starts: 4096
    falsifier_iters: 30
    replay_size: 40000
    q_weight: 1000.0
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
