# Settings of models/pvtol_rccm_p.safetensors (RCCMConfig fields; the rest default): the RCCM-P
# baseline of Zhao et al. (2022) by a gridded SDP, bounding positions and inputs together.
# The margin and the fine C2 grid are what let the cell certificate prove the conditions over
# the continuum (with margin 0 the SDP's metric fails between grid points by up to +0.05).
method: rccm
outputs: [position, input]
degree: 4                          # W(phi, vx) and Y(phi, vx), total degree 4
grid: 9                            # C1d on a 9 x 9 grid over (phi, vx), times the 8 vertices of (vz, phidot, w)
c2_grid: 25                        # C2d and W >= w_min I on a 25 x 25 grid
margin: 0.03                       # C1d <= -0.03 I on the grid
lambdas: [1.2]                     # the rate the margin-0 line search over 0.8..1.7 chose
