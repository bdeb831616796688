# as sdp_a with vz +-1 (the paper's X)
#   .venv/bin/tubeplan train --recipe experiments/near_hover/sdp_b.yaml
system: pvtol
model: runs/near_hover/sdp_b.safetensors
description: 'near-hover probe (docs/verification.md, "A near-hover certified domain"): as sdp_a with vz +-1 (the
  paper''s X)'
stages:
- name: sdp
  method: rccm
  degree: 4
  outputs: [position, input, vx, vz, phidot]
  output_weights: {vx: 0.5, vz: 0.67, phidot: 0.64}
  certified_domain:
    phi: [-0.6, 0.6]
    vx: [-1.5, 1.5]
    phidot: [-1.5, 1.5]
  c2_grid: 25
  margin: 0.03
  verify: {samples: 200000, falsifier_starts: 2000, falsifier_iters: 30}
