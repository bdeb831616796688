# as sdp_b at degree 6 with rows vz 0.8, phidot 0.6
#   .venv/bin/tubeplan train --recipe experiments/near_hover/sdp_c.yaml
system: pvtol
model: runs/near_hover/sdp_c.safetensors
description: 'near-hover probe (docs/verification.md, "A near-hover certified domain"): as sdp_b at degree 6 with
  rows vz 0.8, phidot 0.6'
stages:
- name: sdp
  method: rccm
  degree: 6
  outputs: [position, input, vx, vz, phidot]
  output_weights: {vx: 0.5, vz: 0.8, phidot: 0.6}
  certified_domain:
    phi: [-0.6, 0.6]
    vx: [-1.5, 1.5]
    phidot: [-1.5, 1.5]
  c2_grid: 25
  margin: 0.03
  verify: {samples: 200000, falsifier_starts: 2000, falsifier_iters: 30}
