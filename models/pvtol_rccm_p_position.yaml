# Settings of models/pvtol_rccm_p.safetensors (RCCMConfig fields; the rest default): the RCCM-P
# baseline of Zhao et al. (2022) by a gridded SDP, bounding positions only (its input tube is unbounded in practice).
method: rccm
outputs: [position]
degree: 4                          # W(phi, vx) and Y(phi, vx), total degree 4
grid: 9                            # 9 x 9 grid over (phi, vx), times the 8 vertices of (vz, phidot, w)
lambdas: [0.8, 1.0, 1.2, 1.4, 1.7] # line search over the contraction rate
