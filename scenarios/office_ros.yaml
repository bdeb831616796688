# The example ROS map_server map (scenarios/maps/office.yaml, a 44 x 33 m office as SLAM draws it):
# from a desk in the lower-left room, along the hall, to the upper-right room. The workspace is the
# map's extent; unknown cells (outside the walls) count as occupied.
name: office_ros
map: {file: maps/office.yaml}
start: {position: [3.0, 2.5]}
goal: {position: [38.0, 27.0], tolerance: 0.1}
vehicle_radius: 0.1
sigma: 0.2
model: models/pvtol_nnrccm_states_xcert.safetensors   # budget-0 tubes, sigma_c 0.524: certified end to end at this wind
planner: {seed: 0, domain_fallback: 0.25}
closed_loop: {runs: 5, seed: 0}
expect: solvable
