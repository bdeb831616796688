# A cluttered field of circles and boxes between the start and the goal.
name: cluttered
workspace: {x: [-1.0, 15.0], z: [-3.0, 9.0]}
start: {position: [0.0, 0.0]}
goal: {position: [14.0, 6.0], tolerance: 0.1}
obstacles:
  - {type: circle, center: [2.5, 1.5], radius: 0.7}
  - {type: circle, center: [4.0, -1.5], radius: 0.8}
  - {type: circle, center: [5.5, 3.5], radius: 0.9}
  - {type: circle, center: [7.5, 0.5], radius: 0.7}
  - {type: circle, center: [9.0, 5.0], radius: 0.8}
  - {type: circle, center: [11.0, 2.0], radius: 0.9}
  - {type: circle, center: [12.5, 7.0], radius: 0.6}
  - {type: box, min: [3.0, 5.5], max: [4.5, 9.0]}
  - {type: box, min: [8.5, -3.0], max: [10.0, -0.5]}
vehicle_radius: 0.1
sigma: 0.2               # lighter than the paper's 1: the shipped model's input tube fits U only below ~0.9
model: models/pvtol_nnrccm_position_input.safetensors   # the planner's reference scene: its tubes at sigma 0.2 are the statistical 1% rows
planner: {time_weight: 10.0, seed: 0, domain_fallback: 0.25}   # knots: chosen by the estimated duration
closed_loop: {runs: 10, seed: 0}
expect: solvable
