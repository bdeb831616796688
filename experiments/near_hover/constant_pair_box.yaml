# a constant metric and a linear gain (the SDP at degree 0) on sdp_a's box
#   .venv/bin/tubeplan train --recipe experiments/near_hover/constant_pair_box.yaml
system: pvtol
model: runs/near_hover/constant_pair_box.safetensors
description: 'near-hover probe (docs/verification.md, "A near-hover certified domain"): a constant metric and a
  linear gain (the SDP at degree 0) on sdp_a''s box'
stages:
- name: sdp
  method: rccm
  degree: 0
  lambdas: [0.2, 0.4, 0.7]
  outputs: [position, input, vx, vz, phidot]
  output_weights: {vx: 0.5, vz: 0.67, phidot: 0.64}
  certified_domain:
    phi: [-0.6, 0.6]
    vx: [-1.5, 1.5]
    vz: [-0.8, 0.8]
    phidot: [-1.5, 1.5]
  c2_grid: 25
  margin: 0.03
  verify: {samples: 200000, falsifier_starts: 2000, falsifier_iters: 30}
