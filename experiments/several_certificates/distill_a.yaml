# the RCCM-P SDP of the near-hover box (experiments/near_hover/sdp_d.yaml, proven 0.721 / 0.833,
# phidot 1.31) distilled into the paper's networks on the same box: W(x) and the controller's
# Jacobian fitted to the SDP's W(phi, vx) and K(x) = Y W^-1, then certified pointwise as every
# learned model is
#   .venv/bin/tubeplan train --recipe experiments/near_hover/sdp_d.yaml   # the teacher, first
#   .venv/bin/tubeplan train --recipe experiments/several_certificates/distill_a.yaml
system: pvtol
model: runs/several/distill_a.safetensors
description: 'several certificates (docs/verification.md, "Several certificates for one controller"): the near-hover
  SDP distilled into the networks on its own box'
stages:
- name: distill-sdp-d
  objective: distill
  teacher: runs/near_hover/sdp_d.safetensors
  metric_unactuated_only: true
  w_lb: 0.0001
  outputs: [position, input, vx, vz, phidot]
  output_weights: {vx: 0.5, vz: 0.85, phidot: 0.64}
  lam: 1.0
  lam_margin: 0.2
  certified_domain:
    phi: [-0.6, 0.6]
    vx: [-1.5, 1.5]
    vz: [-0.8, 0.8]
    phidot: [-1.5, 1.5]
  error_box: {px: 0.6, pz: 0.6, phi: 0.4, vx: 0.8, vz: 0.75, phidot: 1.2}
  epochs: 12
  lr: 0.001
  lr_schedule: cosine
  lr_final: 1.0e-05
  mining_samples: 0
  boundary_fraction: 0.3
  verify: {samples: 200000, falsifier_starts: 2000, falsifier_iters: 30}
