# The RCCM-P baseline of Zhao et al. (2022) for the Quadrotor, by the cutting-plane scheme of
# tubeplan/certify/rccm/cutting.py (the dense gridded SDP of the PVTOL recipes would need about
# 4 TB here and is refused). RCCMConfig fields; the rest default.
#
# - Degree 0: W and Y constant (the geodesic is the straight line, u = u* + Y W^-1 (x - x*)).
#   C1d then depends on the attitude (phi, theta), gridded, and is affine in the thrust f (its two
#   vertices); the disturbance does not enter it. A degree-1 W(v), Y(v) (velocities at their
#   vertices: 2 x 2 attitudes x 128 vertices) is feasible on the paper's X at the grid corners but
#   took 1 to 6 minutes per Clarabel solve on this shared machine, with off-grid violations left
#   after two rounds. On the certified domain below it converges in two rounds (alpha 1.582 on the
#   cut set against 1.732 here) but its geodesic needs the NLP at every step and its five gridded
#   coordinates put the cell certificate out of reach; not shipped.
# - Certified domain: the paper's X (phi, theta in +-pi/3, f in [0.5 g, 2 g]) admits no constant
#   metric at any lambda tried (0.02, 0.1, 0.3, 0.5, 1, 2: infeasible already on a 7 x 7 grid), so the certificate
#   is claimed on phi, theta in +-pi/6 and f in [0.75 g, 1.25 g] (the tracking protocol's
#   references stay within +-0.11 rad and f in [9.55, 10.1]); the system's own X is unchanged.
# - Output z = [positions; 0.1 inputs]: positions alone buy a 0.02 tube with gains of 8e5 that the
#   100 Hz simulation cannot fly (it diverges); the weighted input row bounds the gains (|K| about 60).
# - Cutting planes: C1d <= -0.03 I on a 3 x 3 attitude grid times the f vertices, then rounds that
#   add the 30 worst of 2,000 fresh attitude samples (x 2 vertices) where lambda_max(C1d) > -0.015.
#   .venv/bin/tubeplan train --recipe recipes/quadrotor_rccm_position_input.yaml
system: quadrotor
model: models/quadrotor_rccm_position_input.safetensors
recommended: true
description: Quadrotor RCCM-P (SDP by cutting planes, constant metric, z = [positions; 0.1 inputs]) on phi, theta +-pi/6, f in [0.75 g, 1.25 g]; needs no other model.
stages:
  - name: sdp
    method: rccm
    scheme: cutting_plane
    degree: 0
    grid: 3
    lambdas: [0.5, 1.0, 2.0]
    outputs: [position, input]
    output_weights: {input: 0.1}
    margin: 0.03
    cut_rounds: 10
    cut_samples: 2000
    cut_add: 30
    certified_domain: {phi: [-0.5235987755982988, 0.5235987755982988], theta: [-0.5235987755982988, 0.5235987755982988], f: [7.3575, 12.2625]}
    verify: {samples: 1000000, falsifier_starts: 10000, falsifier_iters: 50}
