# learned_stage2e trained 20 epochs more without the C3 hinge (c3_weight 0): the certificate is C1 and C2 at the learned controller, and C3 only constrains the metric
#   .venv/bin/tubeplan train --recipe experiments/near_hover/learned_stage3c.yaml
system: pvtol
model: runs/near_hover/learned_stage3c.safetensors
description: 'near-hover probe (docs/verification.md, "A near-hover certified domain"): learned_stage2e trained
  20 epochs more without the C3 hinge (c3_weight 0): the certificate is C1 and C2 at the learned controller, and
  C3 only constrains the metric'
stages:
- name: hover-box-no-c3
  outputs: [position, input, vx, vz, phidot]
  output_weights: {position: 1.2, input: 0.9, vx: 0.5, vz: 0.6, phidot: 0.45}
  certified_domain:
    phi: [-0.6, 0.6]
    vx: [-1.5, 1.5]
    vz: [-0.9, 0.9]
    phidot: [-1.5, 1.5]
  error_box: {px: 0.6, pz: 0.6, phi: 0.4, vx: 1.1, vz: 0.75, phidot: 1.45}
  objective: tail
  epochs: 20
  tube_warmup_epochs: 0
  lr_schedule: cosine
  lr: 0.0001
  lr_final: 5.0e-06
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
  init_from: runs/near_hover/learned_stage2e.safetensors
  c3_weight: 0.0
