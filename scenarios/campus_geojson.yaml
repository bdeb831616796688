# The example GeoJSON map (scenarios/maps/campus.geojson, coordinates in metres): an L-shaped library,
# U-shaped labs, a hall around a courtyard (a polygon with a hole) and two sheds, crossed from the
# south-west corner to the courtyard's far side. Non-convex buildings are split into convex pieces.
name: campus_geojson
map: {file: maps/campus.geojson}
workspace: {x: [0.0, 56.0], z: [0.0, 40.0]}
start: {position: [2.0, 2.0]}
goal: {position: [33.0, 13.0], tolerance: 0.1}
vehicle_radius: 0.1
sigma: 0.2
model: models/pvtol_nnrccm_states_xcert.safetensors   # budget-0 tubes, sigma_c 0.524: certified end to end at this wind
planner: {seed: 0, domain_fallback: 0.25}
closed_loop: {runs: 5, seed: 0}
expect: solvable
