"""The bundled SITL: many simulated quadrotors in one process, each speaking MAVLink 2 like a
PX4 or ArduPilot vehicle over its own UDP ports.

Cores (``physics``, ``control``, ``world``) are vectorised pure functions; ``sim`` steps them
in lockstep with the autopilot logic (``vehicle``, ``px4``, ``ardupilot``); ``endpoint`` and
``udp`` carry MAVLink; ``runner`` and ``cli`` run it against the clock.
"""
