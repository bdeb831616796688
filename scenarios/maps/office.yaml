# A ROS map_server map (as SLAM writes it): 0.1 m cells, walls black, free white, unknown grey.
image: office.pgm
resolution: 0.1
origin: [-2.0, -1.5, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
mode: trinary
