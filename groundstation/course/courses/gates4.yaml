# The reference paper's teleoperation task: four gates at different altitudes and depths,
# crossed in order, with a sphere inside gate 2 that the swarm has to split around.
# ENU metres about the simulation origin (vehicle 1's home); yaw in degrees, 0 faces north.
name: gates4
description: four gates, a sphere inside gate 2
start_altitude_m: 3.0                                                            # m
obstacles:
  - {type: gate, name: gate1, center: [3, 16, 3.5], width: 7, height: 4.5, yaw: 0}    # m
  - {type: gate, name: gate2, center: [3, 32, 5.0], width: 9, height: 5.5, yaw: 0}    # m
  - {type: sphere, name: ball, center: [3, 32, 5.0], radius: 0.6}                     # m
  - {type: gate, name: gate3, center: [-2, 48, 6.5], width: 7, height: 4.5, yaw: 0}   # m
  - {type: gate, name: gate4, center: [5, 64, 4.0], width: 7, height: 4.5, yaw: 0}    # m
