# The RCCM-P baseline bounding positions only (its input tube is unbounded in practice)
# (RCCMConfig fields; the rest default: degree 4, lambdas [1.2], one rate: 1.4 was chosen at
# margin 0, 1.2 is the one certified here). A 9 x 9 grid with margin 0.03 fails C1 between grid
# points, and W >= 1e-3 I on the grid left W indefinite between them: grid 13 and W >= 0.02 I are
# what the cell certificate proves.
#   .venv/bin/tubeplan train --recipe recipes/pvtol_rccm_position.yaml
system: pvtol
model: models/pvtol_rccm_position.safetensors
description: PVTOL RCCM-P, positions only (SDP metric), certified over the continuum; needs no other model.
stages:
  - name: sdp
    method: rccm
    outputs: [position]
    grid: 13                           # C1d on a 13 x 13 grid over (phi, vx), times the 8 vertices of (vz, phidot, w)
    c2_grid: 25                        # C2d and W >= w_min I on a 25 x 25 grid
    margin: 0.03
    w_min: 0.02
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
