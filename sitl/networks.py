"""How the vehicles are spread over MAVLink networks.

One network's system ids are 1..255, and 255 is the usual ground-station id, so it holds at
most 254 vehicles. A larger swarm is split into networks (the simulator sends each to a GCS
port of its own), and every network numbers its vehicles from the first system id again.
"""

from __future__ import annotations

MAX_NETWORK_SIZE = 254


def network_count(drones: int, network_size: int = MAX_NETWORK_SIZE) -> int:
    """How many networks ``drones`` vehicles take, ``network_size`` to a network."""
    return -(-drones // network_size)


def balanced_network_size(drones: int) -> int:
    """Vehicles per network when ``drones`` are split evenly over as few networks as hold them."""
    return -(-drones // network_count(drones))


def network_of(i: int, network_size: int) -> int:
    """The network of vehicle i, vehicles grouped ``network_size`` at a time."""
    return i // network_size


def sysid_of(i: int, first: int = 1, network_size: int = MAX_NETWORK_SIZE) -> int:
    """Vehicle i's system id: ``first`` plus its index on its network, kept in 1..254."""
    return (first - 1 + i % network_size) % MAX_NETWORK_SIZE + 1
