# a certificate of its own for the phidot: the controller of rate_c held (rate_b's, trained on the wide
# box), its metric trained 20 epochs for the phidot tube alone at lambda 0.85 on phidot +-1.8 (error set
# phidot 1.35), vz in [-0.9, 0.8], with the falsifier's restart round in training from the start
#   .venv/bin/tubeplan train --recipe experiments/several_certificates/own_phidot_rc.yaml
system: pvtol
model: runs/several/own_phidot_rc.safetensors
description: 'several certificates (docs/verification.md, session 18): the controller of rate_c held, a
  metric trained for the phidot tube alone with the restart round, vz in [-0.9, 0.8], phidot +-1.8'
stages:
- name: own-phidot-metric
  outputs: [phidot]
  train_controller: false
  lam: 0.85
  certified_domain:
    phi: [-0.6, 0.6]
    vx: [-1.5, 1.5]
    vz: [-0.9, 0.8]
    phidot: [-1.8, 1.8]
  error_box: {px: 0.6, pz: 0.6, phi: 0.4, vx: 0.8, vz: 0.75, phidot: 1.35}
  objective: tail
  epochs: 20
  tube_warmup_epochs: 0
  lr_schedule: cosine
  lr: 0.0003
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
  init_from: runs/several/rate_c.safetensors
