# The published scenario of Zhao et al. (2022) at the paper's sigma = 1 (as scenarios/zhao2022.yaml),
# planned and flown with the learned NN-RCCM-P model: its verified input tube (0.642 N) fits inside
# U and its position tube (0.654 m) passes between the obstacles, but its vz tube (0.877 m/s) leaves
# the nominal only |vz| <= 0.12 m/s inside X, so the climb to the goal needs more than the 60 s of
# the RCCM-P scenario (the planner estimates 86 s from the seed path and chooses its knots by it).
name: zhao2022_nnrccm
workspace:
  x: [-1.0, 12.0]        # px bounds (m)
  z: [-1.0, 12.0]        # pz bounds (m)
start:
  position: [0.0, 0.0]   # hover here (a full 6-state `state:` may be given instead)
goal:
  position: [10.0, 10.0]
  tolerance: 0.1         # final nominal position within 0.1 m; attitude and velocities zero
obstacles:
  - {type: circle, center: [3.0, 5.0], radius: 0.8}
  - {type: circle, center: [5.5, 7.0], radius: 0.8}
  - {type: circle, center: [6.0, 4.0], radius: 0.8}
  - {type: circle, center: [11.0, 5.0], radius: 0.8}
vehicle_radius: 0.0      # added to the position tube when obstacles are inflated
sigma: 1.0               # disturbance bound ||w|| <= sigma; must not exceed the model's
model: models/pvtol_nnrccm_position_input.safetensors
planner:
  substeps: 1            # RK4 steps per interval (the planner adds one where a knot lands > 1 cm off the fine flight)
  time_weight: 10.0      # cost = integral ||u - u_hover||^2 dt + time_weight * T (Zhao et al.)
  max_time: 120.0        # cap: the vz tube (0.877) leaves the nominal |vz| <= 0.12 m/s; the plan takes ~81 s
  ompl_planner: RRTConnect
  ompl_time: 0.5
  seed: 0
  domain_fallback: 0.4   # the phidot tube (3.82) exceeds X's half-width: keep the nominal 40% of it
                         # inside X (room for the controller, not a certificate)
closed_loop:
  runs: 5                # per disturbance kind: paper protocol, constant push (+x, -x), wind
  dt: 0.01
  seed: 0
expect: solvable
