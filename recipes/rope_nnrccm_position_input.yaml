# The rope's NN-RCCM-P model (z = the gripper's position and the input), on the learned rope model
# (system rope: the dynamics fitted to the demonstrations, the model error lumped into its 18-D
# disturbance, ||w|| <= 1; docs/rope.md). Small networks and budget so that it trains in minutes on
# one shared core; the free end's tube follows from the position and angle tubes verify prints.
#   .venv/bin/tubeplan train --recipe recipes/rope_nnrccm_position_input.yaml
system: rope
model: models/rope_nnrccm_position_input.safetensors
description: Rope NN-RCCM-P on the learned rope model (hidden 32 x 32, 6,144 samples, 10 epochs, error box 0.2); needs models/rope_dynamics.safetensors.
stages:
  - name: eigen
    hidden: [32, 32]
    samples: 6144
    error_box: 0.2
    lam: 0.3
    batch_size: 512
    epochs: 10
    mining_samples: 2048
    tube_warmup_epochs: 3
    outputs: [position, input]
    lr_schedule: cosine
    verify: {samples: 20000, falsifier_starts: 400, falsifier_iters: 20}
