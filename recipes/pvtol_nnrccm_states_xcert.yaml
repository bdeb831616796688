# PVTOL NN-RCCM-P on a reshaped certified domain (issue 12): models/pvtol_nnrccm_states_cegis.safetensors
# fine-tuned on X_cert with phidot in [-1.7, 1.7] (the paper's X: +-1.05) and per-state error sets
# (phidot 1.45, vx 1.1, the others 1), so that the phidot tube the planner's envelope is bound by
# fits; the state rows lighter (0.5 vx, 0.6 vz, 0.45 phidot), the position and input rows heavier
# in the third stage, the tail of the tube objective at 0.2-0.3% of each batch, 8,192 falsifier
# climbs on lambda_max(Q) and 1,024 on mu and on each output's b per epoch. The last stage trains
# nothing (epochs: 0): it certifies the third stage's networks on X_cert narrowed to vx +-1.8 and
# vz +-0.9, because the falsifier's largest mu and b sit at x on the corners of those faces
# (docs/verification.md); training on the narrowed domain lost budget 0 (run c10 there). It is
# verified with a falsifier four times the default (40,000 starts): the default one read its
# budget-0 tubes 0.4% low.
#   .venv/bin/tubeplan train --recipe recipes/pvtol_nnrccm_states_xcert.yaml
system: pvtol
model: models/pvtol_nnrccm_states_xcert.safetensors
recommended: true
description: >-
  PVTOL NN-RCCM-P on X_cert (vx +-1.8, vz +-0.9, phidot +-1.7), three tail stages and a certification stage starting from
  models/pvtol_nnrccm_states_cegis.safetensors (made by recipes/pvtol_nnrccm_states_cegis.yaml; train that first).
stages:
  - name: phidot-1.5
    init_from: models/pvtol_nnrccm_states_cegis.safetensors
    outputs: [position, input, vx, vz, phidot]
    output_weights: {vx: 0.5, vz: 0.6, phidot: 0.45}
    certified_domain: {phidot: [-1.5, 1.5]}
    error_box: {phidot: 1.3, vx: 1.1}
    objective: tail
    epochs: 20
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    lr_final: 0.000005
    lam_margin: 0.05
    margin: 0.08
    tube_weight: 1.0
    tail_fraction: 0.003
    state_anchored_fraction: 0.3
    boundary_fraction: 0.5
    falsifier_starts: 8192
    falsifier_tail_starts: 1024
    falsifier_iters: 30
    replay_size: 40000
    q_weight: 1000.0
    verify: {samples: 200000, falsifier_starts: 2000, falsifier_iters: 30}
  - name: phidot-1.7
    outputs: [position, input, vx, vz, phidot]
    output_weights: {vx: 0.5, vz: 0.6, phidot: 0.45}
    certified_domain: {phidot: [-1.7, 1.7]}
    error_box: {phidot: 1.45, vx: 1.1}
    objective: tail
    epochs: 20
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    lr_final: 0.000005
    lam_margin: 0.05
    margin: 0.08
    tube_weight: 1.0
    tail_fraction: 0.002
    state_anchored_fraction: 0.3
    boundary_fraction: 0.5
    falsifier_starts: 8192
    falsifier_tail_starts: 1024
    falsifier_iters: 30
    replay_size: 40000
    q_weight: 1000.0
    verify: {samples: 200000, falsifier_starts: 2000, falsifier_iters: 30}
  - name: heavier-position-input
    outputs: [position, input, vx, vz, phidot]
    output_weights: {position: 1.05, input: 1.1, vx: 0.5, vz: 0.6, phidot: 0.45}
    certified_domain: {phidot: [-1.7, 1.7]}
    error_box: {phidot: 1.45, vx: 1.1}
    objective: tail
    epochs: 20
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    lr_final: 0.000005
    lam_margin: 0.05
    margin: 0.08
    tube_weight: 1.0
    tail_fraction: 0.002
    state_anchored_fraction: 0.3
    boundary_fraction: 0.5
    falsifier_starts: 8192
    falsifier_tail_starts: 1024
    falsifier_iters: 30
    replay_size: 40000
    q_weight: 1000.0
    verify: {samples: 200000, falsifier_starts: 2000, falsifier_iters: 30}
  - name: certify-narrower-vx-vz
    outputs: [position, input, vx, vz, phidot]
    output_weights: {position: 1.05, input: 1.1, vx: 0.5, vz: 0.6, phidot: 0.45}
    certified_domain: {vx: [-1.8, 1.8], vz: [-0.9, 0.9], phidot: [-1.7, 1.7]}
    error_box: {phidot: 1.45, vx: 1.1}
    objective: tail
    epochs: 0
    tube_warmup_epochs: 0
    lr_schedule: cosine
    lr: 0.0001
    lr_final: 0.000005
    lam_margin: 0.05
    margin: 0.08
    tube_weight: 1.0
    tail_fraction: 0.002
    state_anchored_fraction: 0.3
    boundary_fraction: 0.5
    falsifier_starts: 8192
    falsifier_tail_starts: 1024
    falsifier_iters: 30
    replay_size: 40000
    q_weight: 1000.0
    verify: {samples: 1000000, falsifier_starts: 40000, falsifier_iters: 50}
