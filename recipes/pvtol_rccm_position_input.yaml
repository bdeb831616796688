# The RCCM-P baseline of Zhao et al. (2022) by a gridded SDP, bounding positions and inputs together
# (RCCMConfig fields; the rest default: degree 4 in (phi, vx), C1d on a 9 x 9 grid of (phi, vx)
# times the 8 vertices of (vz, phidot, w), lambdas [1.2] (the rate the margin-0 line search over
# 0.8..1.7 chose), z = [positions; inputs]). The margin and the fine C2 grid are what let the cell
# certificate prove the conditions over the continuum (with margin 0 the SDP's metric fails
# between grid points by up to +0.05).
#   .venv/bin/tubeplan train --recipe recipes/pvtol_rccm_position_input.yaml
system: pvtol
model: models/pvtol_rccm_position_input.safetensors
description: PVTOL RCCM-P (SDP metric, positions and inputs), certified over the continuum; needs no other model.
stages:
  - name: sdp
    method: rccm
    c2_grid: 25                        # C2d and W >= w_min I on a 25 x 25 grid
    margin: 0.03                       # C1d <= -0.03 I on the grid
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
