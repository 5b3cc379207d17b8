"""Vehicle ids across MAVLink networks.

One MAVLink network has system ids 1..255, and 255 is the usual ground-station id, so it holds
at most 254 vehicles. A larger swarm is flown over several networks (radios, ports), each with
system ids of its own. gs keys every vehicle by one integer, its vehicle id: the system id on
network 0, and ``256 * n + sysid`` on network n. A single-network fleet's vehicle ids are its
system ids.
"""

from __future__ import annotations

NETWORK_STRIDE = 256
MAX_NETWORKS = 64


def vehicle_id(network: int, sysid: int) -> int:
    return network * NETWORK_STRIDE + sysid


def network_of(vid: int) -> int:
    return vid // NETWORK_STRIDE


def sysid_of(vid: int) -> int:
    """The system id on the wire."""
    return vid % NETWORK_STRIDE


def label(vid: int) -> str:
    """How a vehicle is named to people: ``17`` on network 0, ``1:17`` (network:sysid) beyond."""
    network, sysid = divmod(vid, NETWORK_STRIDE)
    return str(sysid) if network == 0 else f"{network}:{sysid}"
