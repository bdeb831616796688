# rate_a trained 20 epochs more at a faster rate still (lambda 0.85, trained at 0.9), on the box
# with vz in [-0.9, 0.8]: a stiffer controller for the tracking figure
#   .venv/bin/tubeplan train --recipe experiments/several_certificates/rate_b.yaml
system: pvtol
model: runs/several/rate_b.safetensors
description: 'several certificates (docs/verification.md, "Several certificates for one controller"): rate_a trained
  at lambda 0.85 (0.9 with the margin), vz in [-0.9, 0.8]'
stages:
- name: hover-box-rate-0.85
  outputs: [position, input, vx, vz, phidot]
  output_weights: {position: 1.2, input: 0.9, vx: 0.5, vz: 0.6, phidot: 0.45}
  lam: 0.85
  certified_domain:
    phi: [-0.6, 0.6]
    vx: [-1.5, 1.5]
    vz: [-0.9, 0.8]
    phidot: [-1.5, 1.5]
  error_box: {px: 0.6, pz: 0.6, phi: 0.4, vx: 0.8, vz: 0.75, phidot: 1.2}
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
  init_from: runs/several/rate_a.safetensors
