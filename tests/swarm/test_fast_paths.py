"""The vectorised rules and safety layer give the same numbers as the brute-force references.

Random swarms, small enough for the O(N^2) references: tightly packed (so that separation
acts on many pairs at once), with speeds over the limit, lost-vehicle obstacles, per-agent
separation gains, k-nearest and field-of-view sensing, and the leader.
"""

from __future__ import annotations

import numpy as np
import pytest

from groundstation.swarm import reynolds, safety
from groundstation.swarm.neighbours import neighbour_sets

from . import reference

SEEDS = range(40)


def _swarm(rng: np.random.Generator, n: int, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    side = max(1.0, spacing_m * n ** (1 / 2))
    pos = np.column_stack([rng.uniform(0, side, n), rng.uniform(0, side, n), rng.uniform(4, 6, n)])
    vel = rng.normal(scale=1.5, size=(n, 3))
    return pos, vel


def _params(rng: np.random.Generator) -> reynolds.ReynoldsParams:
    return reynolds.ReynoldsParams(
        k_coh=float(rng.uniform(0, 1)), k_sep=float(rng.uniform(0, 2)), k_ali=float(rng.uniform(0, 1)),
        k_mig=float(rng.choice([0.0, 0.3])), sensing_radius_m=float(rng.uniform(2, 8)),
        k_nearest=None if rng.random() < 0.5 else int(rng.integers(1, 6)),
        fov_deg=None if rng.random() < 0.5 else float(rng.uniform(90, 300)),
        planar=bool(rng.random() < 0.5),
    )  # fmt: skip


@pytest.fixture(params=["every pair", "kd-tree"])
def rules_path(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    monkeypatch.setattr(reynolds, "DENSE_MAX_AGENTS", 10**6 if request.param == "every pair" else 0)
    return str(request.param)


@pytest.mark.parametrize("seed", SEEDS)
def test_rules_match_the_reference(seed: int, rules_path: str):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 40))
    pos, vel = _swarm(rng, n, spacing_m=2.0)
    params = _params(rng)
    k_sep = rng.uniform(0.5, 2.0, n) if rng.random() < 0.5 else None
    leader = None if rng.random() < 0.3 else 0
    want = reference.rule_accelerations(pos, vel, params, leader, k_sep)
    np.testing.assert_allclose(reynolds.rule_accelerations(pos, vel, params, leader, k_sep), want, rtol=0, atol=1e-9)
    acc, table = reynolds.accelerations(pos, vel, params, leader, k_sep)
    np.testing.assert_allclose(acc, want, rtol=0, atol=1e-9)
    for i in range(n):
        assert sorted(table[i][table[i] >= 0]) == sorted(reference.sensed_by(pos, vel, params, i))


@pytest.mark.parametrize("seed", SEEDS)
def test_neighbour_sets_match_brute_force(seed: int):
    rng = np.random.default_rng(1000 + seed)
    n = int(rng.integers(1, 60))
    pos, vel = _swarm(rng, n, spacing_m=1.5)
    params = _params(rng)
    nb = neighbour_sets(pos, params.sensing_radius_m, params.k_nearest, vel, params.fov_deg)
    assert nb.shape[0] == n
    for i in range(n):
        assert sorted(nb[i][nb[i] >= 0]) == sorted(reference.sensed_by(pos, vel, params, i))


# The safety layer checks every pair for a handful of vehicles and screens pairs through a
# KD-tree and a speed bound for many; each way is pinned on the same random swarms.
PATHS = {
    "default": {},
    "kd-tree, screened": {"DENSE_MAX_POINTS": 0, "SCREEN_MIN_PAIRS": 0},
    "every pair, unscreened": {"DENSE_MAX_POINTS": 10**6, "SCREEN_MIN_PAIRS": 10**9},
}


@pytest.fixture(params=list(PATHS))
def path(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    for name, value in PATHS[request.param].items():
        monkeypatch.setattr(safety, name, value)
    return str(request.param)


@pytest.mark.parametrize("seed", SEEDS)
def test_safety_layer_matches_the_reference(seed: int, path: str):
    rng = np.random.default_rng(2000 + seed)
    n = int(rng.integers(1, 40))
    pos, vel = _swarm(rng, n, spacing_m=float(rng.uniform(0.8, 3.0)))
    vel *= rng.uniform(0.2, 2.5)  # sometimes faster than the speed limit
    cmd = rng.normal(scale=2.0, size=(n, 3))
    prev = cmd + rng.normal(scale=0.2, size=(n, 3))
    hi = pos.max(axis=0) + rng.uniform(-1.0, 3.0, 3)
    limits = safety.SafetyLimits(
        fence_min_enu_m=(-1.0, -1.0, 0.0), fence_max_enu_m=(float(hi[0]), float(hi[1]), 30.0),
        altitude_floor_m=float(rng.uniform(1, 4.5)), altitude_ceiling_m=float(rng.uniform(5.5, 9)),
        max_speed_mps=float(rng.uniform(1.0, 4.0)), max_accel_mps2=float(rng.uniform(1.0, 4.0)),
        min_separation_m=float(rng.uniform(0.8, 2.0)), horizon_s=float(rng.uniform(0.5, 2.0)),
        response_s=float(rng.uniform(0.0, 0.8)),
    )  # fmt: skip
    obstacles = keep = None
    if rng.random() < 0.5:
        obstacles = pos[rng.integers(0, n, 3)] + rng.normal(scale=1.0, size=(3, 3))
        keep = rng.uniform(0.5, 2.0, 3)
    kw = {"obstacles": obstacles, "obstacle_keep_m": keep, "input_age_s": float(rng.choice([0.0, 0.0, 0.0, 0.7]))}
    got, report = safety.apply(pos, vel, cmd, prev, 0.02, limits, **kw)
    want = reference.apply(pos, vel, cmd, prev, 0.02, limits, **kw)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    # The telemetry half made ahead (as a control tick does, before it reads the input): the same.
    scene = safety.prepare(pos, vel, limits, obstacles, keep)
    ahead, report_ahead = safety.apply(pos, vel, cmd, prev, 0.02, limits, input_age_s=kw["input_age_s"], scene=scene)
    np.testing.assert_array_equal(ahead, got)
    assert report_ahead == report
    if n + (0 if obstacles is None else 3) >= 2 and not report.held:
        bounded = safety._bound_box(pos, vel, cmd, *safety._band(limits), limits)
        _, _, acted = reference.separation(pos, vel, bounded, limits, obstacles, keep)
        assert report.separation == acted


def test_dense_swarm_separation_matches_the_reference(path: str):
    """A packed grid where most pairs are inside d_keep and the passes do not settle."""
    rng = np.random.default_rng(7)
    side = 7
    grid = np.array([(i % side, i // side, 0) for i in range(side * side)], dtype=float) * 2.0
    pos = grid + rng.normal(scale=0.2, size=grid.shape) + [0.0, 0.0, 10.0]
    vel = np.tile([1.0, 0.5, 0.0], (len(pos), 1))
    cmd = vel + rng.normal(scale=1.0, size=vel.shape)
    limits = safety.SafetyLimits(fence_min_enu_m=(-20, -20, 0), fence_max_enu_m=(40, 40, 40), altitude_ceiling_m=30.0)
    got, report = safety.apply(pos, vel, cmd, vel, 0.02, limits)
    np.testing.assert_allclose(got, reference.apply(pos, vel, cmd, vel, 0.02, limits), rtol=0, atol=1e-9)
    assert report.separation > len(pos)  # many pairs acted


def test_loop_samples_stay_bounded_and_keep_the_newest():
    from groundstation.flight.loop import LoopStats, Recent

    r: Recent[int] = Recent(cap=100)
    for i in range(10_000):
        r.append(i)
    assert 100 <= len(r) <= 200 and r[-1] == 9999 and r == list(range(10_000 - len(r), 10_000))
    stats = LoopStats()
    for i in range(70_000):
        stats.jitter_s.append(float(i))
    assert len(stats.jitter_s) <= 60_000 and stats.jitter_s[-1] == 69_999.0
