"""Reynolds rules and spread control: signs, symmetry, equilibria, limits, degenerate input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from groundstation.swarm.neighbours import neighbour_sets
from groundstation.swarm.reynolds import ReynoldsParams, accelerations, pair_equilibrium_m, velocity_commands
from groundstation.swarm.spread import SpreadController, mean_spacing_m, packing_ratio


def _only(**kw) -> ReynoldsParams:  # type: ignore[no-untyped-def]
    base = {"k_coh": 0.0, "k_sep": 0.0, "k_ali": 0.0, "sensing_radius_m": 50.0}
    base.update(kw)
    return ReynoldsParams(**base)


def test_signs_of_the_three_rules():
    pos = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0]])
    vel = np.array([[0.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    coh, _ = accelerations(pos, vel, _only(k_coh=0.5))
    np.testing.assert_allclose(coh, [[2.0, 0, 0], [-2.0, 0, 0]])  # toward each other: k * r_ij
    sep, _ = accelerations(pos, vel, _only(k_sep=1.5))
    np.testing.assert_allclose(sep, [[-1.5, 0, 0], [1.5, 0, 0]])  # apart along -r_ij/|r_ij|
    ali, _ = accelerations(pos, vel, _only(k_ali=1.0))
    np.testing.assert_allclose(ali, [[0, 2.0, 0], [0, -2.0, 0]])  # toward the neighbour's velocity


@given(st.lists(st.lists(st.floats(-20, 20), min_size=3, max_size=3), min_size=2, max_size=12),
       st.floats(0, 2), st.floats(0, 2))  # fmt: skip
@settings(max_examples=100, deadline=None)
def test_symmetric_rules_sum_to_zero_and_never_nan(points, k_coh, k_sep):
    pos = np.array(points)
    vel = np.zeros_like(pos)
    acc, nb = accelerations(pos, vel, ReynoldsParams(k_coh=k_coh, k_sep=k_sep, k_ali=0.0, sensing_radius_m=1e6))
    assert np.isfinite(acc).all()
    # With all-to-all sensing each pair term is antisymmetric, so the total is zero when every
    # agent has the same neighbour count.
    if (nb >= 0).sum(axis=1).min() == len(pos) - 1:
        np.testing.assert_allclose(acc.sum(axis=0), 0.0, atol=1e-6 * max(1.0, np.abs(pos).max()) * (k_coh + k_sep + 1))


def test_coincident_agents_get_no_nan():
    pos = np.zeros((3, 3))
    acc, _ = accelerations(pos, np.zeros((3, 3)), ReynoldsParams())
    assert np.isfinite(acc).all()


def test_neighbour_radius_k_nearest_and_field_of_view():
    pos = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.5, 0, 0], [-9.0, 0, 0]])
    nb = neighbour_sets(pos, radius_m=2.0)
    assert sorted(nb[0][nb[0] >= 0]) == [1]
    assert sorted(nb[1][nb[1] >= 0]) == [0, 2]
    assert (nb[3] < 0).all()
    nb = neighbour_sets(pos, radius_m=100.0, k_nearest=1)
    assert [sorted(r[r >= 0]) for r in nb] == [[1], [0], [1], [0]]
    heading = np.array([[1.0, 0, 0]] * 4)
    nb = neighbour_sets(pos, radius_m=100.0, heading=heading, fov_deg=90.0)
    assert sorted(nb[0][nb[0] >= 0]) == [1, 2]  # agent 3 is behind agent 0
    # The rules use only what is sensed: an agent out of range exerts nothing.
    acc, _ = accelerations(pos, np.zeros((4, 3)), _only(k_coh=1.0, sensing_radius_m=2.0))
    np.testing.assert_allclose(acc[3], 0.0)


def test_velocity_commands_clamp_acceleration_and_speed():
    p = ReynoldsParams(max_speed_mps=2.0, max_accel_mps2=1.0)
    out = velocity_commands(np.array([[1.9, 0, 0]]), np.array([[50.0, 0, 0]]), 0.02, p)
    np.testing.assert_allclose(out, [[1.92, 0, 0]])  # 1 m/s^2 for 20 ms
    out = velocity_commands(np.array([[1.99, 0, 0]]), np.array([[1.0, 0, 0]]), 0.1, p)
    assert np.linalg.norm(out) == pytest.approx(2.0)


def _settle(n: int, p: ReynoldsParams, k_sep=None, steps: int = 3000, seed: int = 0) -> np.ndarray:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    pos = rng.normal(size=(n, 3)) * 2
    vel = np.zeros((n, 3))
    for _ in range(steps):
        acc, _ = accelerations(pos, vel, p, k_sep=k_sep)
        vel = velocity_commands(vel, acc, 0.02, p)
        pos = pos + vel * 0.02
    return pos


def test_pair_equilibrium_spacing():
    p = ReynoldsParams(k_coh=0.5, k_sep=1.5, k_ali=0.6, sensing_radius_m=100)
    pos = _settle(2, p)
    assert np.linalg.norm(pos[1] - pos[0]) == pytest.approx(pair_equilibrium_m(0.5, 1.5), rel=1e-3)


@pytest.mark.parametrize("n", [3, 4, 8, 16])
def test_spread_feed_forward_tracks_the_commanded_spacing(n: int):
    """The derived relation alone (no trim) puts the mean spacing within 15% of the command."""
    k_coh = 0.4
    ctl = SpreadController(k_coh)
    for spread in (2.0, 4.0):
        p = ReynoldsParams(k_coh=k_coh, k_sep=ctl.k_sep(spread, n), k_ali=0.6, sensing_radius_m=100)
        achieved = mean_spacing_m(_settle(n, p, seed=n))
        assert achieved == pytest.approx(spread, rel=0.15), (n, spread, achieved)


def test_spread_trim_removes_a_model_error():
    ctl = SpreadController(0.4, trim_gain_per_s=0.5)
    for _ in range(2000):
        achieved = 0.8 * 3.0 * ctl.trim  # a swarm that packs 20% tighter than the model says
        ctl.update(3.0, achieved, 0.02)
    assert 0.8 * 3.0 * ctl.trim == pytest.approx(3.0, rel=0.01)


def test_packing_ratio_matches_its_table():
    for n, measured in [(6, 0.85), (8, 0.73), (12, 0.61), (16, 0.52), (32, 0.37)]:
        assert packing_ratio(n) == pytest.approx(measured, rel=0.06)


def test_kd_tree_neighbours_scale():
    rng = np.random.default_rng(3)
    pos = rng.uniform(0, 200, size=(1024, 3))
    nb = neighbour_sets(pos, radius_m=15.0)
    tree = cKDTree(pos)
    for i in (0, 500, 1023):
        expected = sorted(set(tree.query_ball_point(pos[i], 15.0)) - {i})
        assert sorted(nb[i][nb[i] >= 0]) == expected
