# The published reference scenario (at a lighter wind, sigma = 0.2) of Zhao et al. (2022), "Tube-certified trajectory tracking
# for nonlinear systems with robust control contraction metrics": four circular obstacles of
# radius 0.8 between the start (0, 0) and the goal (10, 10).
name: zhao2022_light_wind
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
sigma: 0.2               # a lighter wind than the paper's sigma = 1 (see README, Status)
model: models/pvtol_nnrccm_states_xcert.safetensors   # budget-0 tubes, sigma_c 0.524: certified end to end at this wind
planner:
  substeps: 1            # RK4 steps per interval (the planner adds one where a knot lands > 1 cm off the fine flight)
  time_weight: 10.0      # cost = integral ||u - u_hover||^2 dt + time_weight * T (Zhao et al.)
  max_time: 120.0        # cap on the final time (s); without it: 3 x the duration estimated from the seed
  ompl_planner: RRTConnect
  ompl_time: 0.5
  seed: 0
  domain_fallback: 0.25  # the phidot tube exceeds X's half-width: keep the nominal 25% of it inside
                         # X (room for the controller, not a certificate; 0.1 let 9 of 10 runs leave)
closed_loop:
  runs: 10               # per disturbance kind: paper protocol, constant push (+x, -x), wind
  dt: 0.01
  seed: 0
expect: solvable
