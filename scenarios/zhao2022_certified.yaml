# The published reference scenario of Zhao et al. (2022) at the largest wind the learned
# certified-domain model is self-consistent at: models/pvtol_nnrccm_states_xcert.safetensors has
# budget-0 tubes (position 0.961, input 0.971 per unit sigma) and sigma_c 0.524, so at sigma 0.52
# the plan is certified end to end (budget-0 tubes, sigma <= sigma_c, the nominal inside X_cert
# shrunk by the state tubes, no fallback). At sigma = 1 the same model's input tube leaves no room
# inside U and the plan says "not certified" (scenarios/zhao2022_nnrccm.yaml with this model).
name: zhao2022_certified
workspace:
  x: [-1.0, 12.0]        # px bounds (m)
  z: [-1.0, 12.0]        # pz bounds (m)
start:
  position: [0.0, 0.0]   # hover here
goal:
  position: [10.0, 10.0]
  tolerance: 0.1         # final nominal position within 0.1 m; attitude and velocities zero
obstacles:
  - {type: circle, center: [3.0, 5.0], radius: 0.8}
  - {type: circle, center: [5.5, 7.0], radius: 0.8}
  - {type: circle, center: [6.0, 4.0], radius: 0.8}
  - {type: circle, center: [11.0, 5.0], radius: 0.8}
vehicle_radius: 0.0      # added to the position tube when obstacles are inflated
sigma: 0.52              # below the model's consistent sigma 0.524
model: models/pvtol_nnrccm_states_xcert.safetensors
planner:
  substeps: 1
  time_weight: 10.0      # cost = integral ||u - u_hover||^2 dt + time_weight * T (Zhao et al.)
  max_time: 120.0
  ompl_planner: RRTConnect
  ompl_time: 0.5
  seed: 0
closed_loop:
  runs: 5                # per disturbance kind: paper protocol, constant push (+x, -x), wind
  dt: 0.01
  seed: 0
expect: solvable
