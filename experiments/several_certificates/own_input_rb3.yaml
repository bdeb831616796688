# own_input_rb2 trained 10 epochs more the same way, against the points that set its budget-0 tube: the
# falsifier's restart round in training (as the verifier does), more tail starts, a thinner tail
#   .venv/bin/tubeplan train --recipe experiments/several_certificates/own_input_rb3.yaml
system: pvtol
model: runs/several/own_input_rb3.safetensors
description: 'several certificates (docs/verification.md, "Several certificates for one controller"): the controller
  of rate_b held, the input metric trained 20 epochs more on the restart round of the falsifier, vz in [-0.9, 0.8], phidot +-1.8'
stages:
- name: own-input-metric-restarts-2
  outputs: [input]
  train_controller: false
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
  init_from: runs/several/own_input_rb2.safetensors
