# A wall across the whole workspace: no plan exists, and tubeplan must say so.
name: wall
workspace: {x: [-1.0, 11.0], z: [-4.0, 4.0]}
start: {position: [0.0, 0.0]}
goal: {position: [10.0, 0.0], tolerance: 0.1}
obstacles:
  - {type: box, min: [4.5, -4.0], max: [5.5, 4.0]}
vehicle_radius: 0.1
sigma: 0.2               # lighter than the paper's 1: the shipped model's input tube fits U only below ~0.9
model: models/pvtol_nnrccm_position_input.safetensors   # the planner's reference scene: its tubes at sigma 0.2 are the statistical 1% rows
planner: {ompl_time: 0.3, seed: 0}
closed_loop: {runs: 10, seed: 0}
expect: infeasible
