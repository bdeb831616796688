# RCCM-P with weighted state rows: the SDP of recipes/pvtol_rccm_position_input.yaml with the output
# z = [positions; inputs; 0.5 vx; 0.67 vz; 0.64 phidot], so that the tubes of the states the
# planner constrains leave the nominal room inside X (its consistent sigma is 0.545 where the
# positions-and-inputs design has 0.19), at the price of larger position and input tubes.
#   .venv/bin/tubeplan train --recipe recipes/pvtol_rccm_states.yaml
system: pvtol
model: models/pvtol_rccm_states.safetensors
description: PVTOL RCCM-P with weighted state rows (vx, vz, phidot), certified over the continuum; needs no other model.
stages:
  - name: sdp
    method: rccm
    outputs: [position, input, vx, vz, phidot]
    output_weights: {vx: 0.5, vz: 0.67, phidot: 0.64}
    c2_grid: 25                        # C2d and W >= w_min I on a 25 x 25 grid
    margin: 0.03                       # C1d <= -0.03 I on the grid
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
