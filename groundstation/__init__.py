"""gs: a terminal ground station for flying a drone swarm with your hands."""

__version__ = "0.1.0"
