"""Small courses for the integration tests that fly whole trials: short enough for CI."""

GATE1 = """\
name: gate1
start_altitude_m: 3.0                                                          # m
obstacles:
  - {type: gate, name: gate1, center: [0, 8, 3.0], width: 6, height: 4, yaw: 0}   # m
"""
