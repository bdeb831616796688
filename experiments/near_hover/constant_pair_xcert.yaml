# a constant metric and a linear gain on the X_cert of pvtol_nnrccm_states_xcert
#   .venv/bin/tubeplan train --recipe experiments/near_hover/constant_pair_xcert.yaml
system: pvtol
model: runs/near_hover/constant_pair_xcert.safetensors
description: 'near-hover probe (docs/verification.md, "A near-hover certified domain"): a constant metric and a
  linear gain on the X_cert of pvtol_nnrccm_states_xcert'
stages:
- name: sdp
  method: rccm
  degree: 0
  lambdas: [0.2, 0.4, 0.7]
  outputs: [position, input, vx, vz, phidot]
  output_weights: {vx: 0.5, vz: 0.67, phidot: 0.64}
  certified_domain:
    vx: [-1.8, 1.8]
    vz: [-0.9, 0.9]
    phidot: [-1.7, 1.7]
  c2_grid: 25
  margin: 0.03
  verify: {samples: 200000, falsifier_starts: 2000, falsifier_iters: 30}
