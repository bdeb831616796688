# A wall with one opening: the plan must fit the whole position tube through the gap, so
# feasibility depends on the tube size (gap 2.4 m: passable while tube + vehicle radius < 1.2 m).
name: narrow_gap
workspace: {x: [-1.0, 11.0], z: [-4.0, 4.0]}
start: {position: [0.0, 0.0]}
goal: {position: [10.0, 0.0], tolerance: 0.1}
obstacles:
  - {type: box, min: [4.5, -4.0], max: [5.5, -1.2]}
  - {type: box, min: [4.5, 1.2], max: [5.5, 4.0]}
vehicle_radius: 0.1
sigma: 0.2               # lighter than the paper's 1: the shipped model's input tube fits U only below ~0.9
model: models/pvtol_nnrccm_position_input.safetensors   # the planner's reference scene: its tubes at sigma 0.2 are the statistical 1% rows
planner: {time_weight: 10.0, seed: 0, domain_fallback: 0.25}
closed_loop: {runs: 10, seed: 0}
expect: solvable
