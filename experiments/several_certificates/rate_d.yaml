# rate_c without its phidot row change: rate_b's controller and metric trained 10 epochs on the wide
# box (phidot +-1.8, error set phidot 1.35) with the restart round, rate_b's rows (phidot 0.45), so
# the box's effect is seen apart from the row's (rate_c: phidot 1.84 but the position loop softer)
#   .venv/bin/tubeplan train --recipe experiments/several_certificates/rate_d.yaml
system: pvtol
model: runs/several/rate_d.safetensors
description: 'several certificates (docs/verification.md, session 18): rate_b trained with its controller
  on phidot +-1.8 (error set 1.35), the restart round in training, rate_b rows (phidot 0.45)'
stages:
- name: wide-box-controller
  outputs: [position, input, vx, vz, phidot]
  output_weights: {position: 1.2, input: 0.9, vx: 0.5, vz: 0.6, phidot: 0.45}
  lam: 0.85
  certified_domain:
    phi: [-0.6, 0.6]
    vx: [-1.5, 1.5]
    vz: [-0.9, 0.8]
    phidot: [-1.8, 1.8]
  error_box: {px: 0.6, pz: 0.6, phi: 0.4, vx: 0.8, vz: 0.75, phidot: 1.35}
  objective: tail
  epochs: 10
  tube_warmup_epochs: 0
  lr_schedule: cosine
  lr: 0.0001
  lr_final: 5.0e-06
  lam_margin: 0.05
  margin: 0.08
  tube_weight: 1.0
  tail_fraction: 0.001
  state_anchored_fraction: 0.3
  boundary_fraction: 0.5
  falsifier_starts: 8192
  falsifier_tail_starts: 2048
  falsifier_refine: true
  falsifier_iters: 30
  replay_size: 40000
  q_weight: 1000.0
  verify: {samples: 200000, falsifier_starts: 2000, falsifier_iters: 30}
  init_from: runs/several/rate_b.safetensors
