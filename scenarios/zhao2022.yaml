# The published reference scenario of Zhao et al. (2022), "Tube-certified trajectory tracking
# for nonlinear systems with robust control contraction metrics": four circular obstacles of
# radius 0.8 between the start (0, 0) and the goal (10, 10), at the paper's sigma = 1.
# It is flown with the RCCM-P model (Zhao et al.'s own method, found here by a gridded SDP), whose
# tubes hold at every sample. The learned NN-RCCM-P model plans the same scenario in
# scenarios/zhao2022_nnrccm.yaml, with a longer time limit: its vz tube leaves the nominal a slow climb.
name: zhao2022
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
model: models/pvtol_rccm_position_input.safetensors   # default would be the shipped PVTOL NN-RCCM-P model
planner:
  substeps: 1            # RK4 steps per interval (the planner adds one where a knot lands > 1 cm off the fine flight)
  time_weight: 10.0      # cost = integral ||u - u_hover||^2 dt + time_weight * T (Zhao et al.)
  max_time: 60.0
  ompl_planner: RRTConnect
  ompl_time: 0.5
  seed: 0
  domain_fallback: 0.4   # RCCM-P's vz and phidot tubes exceed X's half-widths: keep the nominal
                         # 40% of the half-width inside X (room for the controller, not a certificate)
closed_loop:
  runs: 5                # per disturbance kind: paper protocol, constant push (+x, -x), wind
                         # (the geodesic controller solves an NLP per step: about 4 ms)
  dt: 0.01
  seed: 0
expect: solvable
