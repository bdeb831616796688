# A bent corridor between convex polygons: the path climbs through a slanted passage.
name: corridor
workspace: {x: [-1.0, 13.0], z: [-2.0, 8.0]}
start: {position: [0.0, 0.0]}
goal: {position: [12.0, 6.0], tolerance: 0.1}
obstacles:
  - {type: polygon, vertices: [[3.0, -2.0], [6.0, -2.0], [8.0, 2.5], [5.0, 2.5]]}
  - {type: polygon, vertices: [[2.0, 3.5], [4.0, 3.5], [6.5, 8.0], [2.0, 8.0]]}
  - {type: polygon, vertices: [[9.0, -2.0], [13.0, -2.0], [13.0, 3.5], [10.0, 3.5]]}
vehicle_radius: 0.1
sigma: 0.2               # lighter than the paper's 1: the shipped model's input tube fits U only below ~0.9
model: models/pvtol_nnrccm_position_input.safetensors   # the planner's reference scene: its tubes at sigma 0.2 are the statistical 1% rows
planner: {time_weight: 10.0, seed: 0, domain_fallback: 0.25}
closed_loop: {runs: 10, seed: 0}
expect: solvable
