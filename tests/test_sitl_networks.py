"""Past 254 vehicles the SITL splits its vehicles into MAVLink networks: each sends to a GCS
port of its own and numbers its vehicles from the first system id again."""

from __future__ import annotations

import pytest

from sitl.endpoint import Fleet, Ports
from sitl.networks import balanced_network_size, network_count
from sitl.sim import SimConfig, Simulation


@pytest.mark.parametrize(("drones", "size"), [(1, 1), (254, 254), (255, 128), (256, 128), (600, 200), (1024, 205)])
def test_networks_are_as_few_as_hold_the_vehicles_and_split_evenly(drones, size):
    assert balanced_network_size(drones) == size
    assert network_count(drones, size) == network_count(drones)


def test_three_hundred_vehicles_on_two_networks_of_150():
    sim = Simulation(SimConfig(drones=300))
    assert (sim.config.per_network, sim.config.networks) == (150, 2)
    ids = [(v.network, v.sysid) for v in sim.vehicles]
    assert ids[:2] == [(0, 1), (0, 2)] and ids[149:151] == [(0, 150), (1, 1)] and ids[-1] == (1, 150)
    assert len(set(ids)) == 300 and len({v.uid for v in sim.vehicles}) == 300


def test_each_network_sends_to_its_own_gcs_port_with_its_own_system_ids():
    sim = Simulation(SimConfig(drones=5, network_size=2, first_sysid=7))
    fleet = Fleet(sim, Ports(gcs_port=15000, api_base_port=15100, gcs_local_base=0, api_local_base=0))
    try:
        gcs = [(link.target[1], link.sysid) for link, _ in fleet.links]
        assert gcs == [(15000, 7), (15000, 8), (15001, 7), (15001, 8), (15002, 7)]
        assert [api.target[1] for _, api in fleet.links] == [15100, 15101, 15102, 15103, 15104]
    finally:
        fleet.close()
