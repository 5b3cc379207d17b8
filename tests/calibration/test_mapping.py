"""The runtime mapping: One-Euro smoothing, untracked hands hold, re-centring, leader scaling."""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np
import pytest

from groundstation.calibration.fit import fit
from groundstation.calibration.mapping import ProfileMapper, evaluate
from groundstation.calibration.profile import FilterSettings, Profile
from groundstation.calibration.schedule import Schedule
from groundstation.hands.filter import OneEuro
from groundstation.hands.frame import HandFrame
from groundstation.hands.recording import Recording
from groundstation.hands.sources.synthetic import SyntheticOperator, preset, record_session


def test_one_euro_holds_a_constant_and_follows_a_step_faster_with_beta():
    still = OneEuro(1, 1.0, 0.0, 1.0)
    assert all(still(k / 100, np.array([5.0]))[0] == 5.0 for k in range(50))

    def settle_time(beta: float) -> float:
        f = OneEuro(1, 1.0, beta, 1.0)
        f(0.0, np.array([0.0]))
        for k in range(1, 500):
            if f(k / 100, np.array([100.0]))[0] > 90.0:
                return k / 100
        return np.inf

    slow, fast = settle_time(0.0), settle_time(0.5)
    # beta = 0: a 1 Hz first-order low-pass at 100 Hz reaches 90% after ln(10) * tau ~ 0.4 s.
    assert slow == pytest.approx(np.log(10) / (2 * np.pi) + 0.03, abs=0.08)
    assert fast < slow / 3
    reset = OneEuro(2, 1.0, 0.0, 1.0)
    reset(0.0, np.array([0.0, 0.0]))
    assert np.isnan(reset(0.01, np.array([np.nan, 1.0]))[0])
    assert reset(0.02, np.array([50.0, 1.0]))[0] == 50.0  # a channel that comes back starts fresh


@pytest.fixture(scope="module")
def common_profile() -> Profile:
    return Profile("c", fit(record_session(preset("common"), Schedule(), seed=1)))


def _rest_frames(
    subject_name: str = "common", shift_mm: float = 0.0, n: int = 60, still: bool = False
) -> list[HandFrame]:
    """A resting operator at 60 Hz (``still``: without tremor or sensor noise either)."""
    subject = preset(subject_name).with_(dropout_per_s=0.0, drift_mm_per_sqrt_s=0.0)
    if still:
        subject = subject.with_(tremor_mm=0.0, noise_mm=0.0, noise_deg=0.0)
    op = SyntheticOperator(subject, seed=3)
    t = np.arange(n) / 60.0
    track = op.render(t, lambda tt: (np.zeros((len(tt), 4)), np.zeros((len(tt), 4))))
    track.palm_mm["right"][:, 1] += shift_mm
    track.tips_mm["right"][:, :, 1] += shift_mm
    return [track.frame(i) for i in range(n)]


def test_a_lost_hand_gives_no_value_and_the_command_holds(common_profile: Profile):
    mapper = ProfileMapper(common_profile)
    frames = _rest_frames()
    out = mapper.update(frames[0])
    assert out.tracked and all(out.value[d] is not None for d in "xyzs")
    lost = mapper.update(HandFrame(frames[1].t_s, None, frames[1].left))
    assert not lost.tracked and all(lost.value[d] is None for d in "xyzs")
    assert mapper.command(lost) is None  # nothing tracked: the dead-man holds the swarm
    cmd = mapper.command(out)
    assert cmd is not None and abs(cmd.z) < 0.15


def test_a_position_dof_whose_hand_is_lost_holds_its_value_instead_of_returning_to_rest():
    strategies = {"x": preset("common").strategies["x"], "z": preset("left-hand").strategies["z"]}
    from groundstation.hands.sources.synthetic import Subject

    profile = Profile("two", fit(record_session(Subject("two", strategies), Schedule(), seed=2)))
    mapper = ProfileMapper(profile, smooth=False)
    assert profile.dofs["x"].trusted and profile.dofs["z"].trusted
    frames = _rest_frames()
    mapper.update(frames[0])
    moved = frames[1].right.palm_mm[0] + 80.0  # the right hand 80 mm right: x = +1 m
    right = frames[1].right
    shifted = type(right)((moved, *right.palm_mm[1:]), right.quat_wxyz,
                          tuple((t[0] + 80.0, t[1], t[2]) for t in right.tips_mm))  # fmt: skip
    held = mapper.command(mapper.update(HandFrame(0.1, shifted, frames[1].left)))
    assert held is not None and held.x == pytest.approx(0.5, abs=0.1)  # 1 m of a 2 m range
    lost = mapper.command(mapper.update(HandFrame(0.2, None, frames[2].left)))
    assert lost is not None and lost.x == held.x  # the right hand is lost: x holds, z still flies


def _lose(rec: Recording, hand: str, t0: float, t1: float) -> Recording:
    """``rec`` with ``hand`` untracked from ``t0`` to ``t1`` (the tracker lost it)."""
    out = copy.deepcopy(rec)
    t = out.track.t_s
    out.track.present[hand][(t >= t0) & (t < t1)] = False
    return out


def _without_fallbacks(profile: Profile) -> Profile:
    return Profile(profile.name, {d: replace(m, fallback={}) for d, m in profile.dofs.items()}, filter=profile.filter)


def test_a_two_hand_velocity_dof_flies_on_the_other_hand_while_one_is_lost():
    subject = preset("rotation-velocity").with_(dropout_per_s=0.0)
    profile = Profile("r", fit(record_session(subject, Schedule(), seed=4)))
    y = profile.dofs["y"]
    assert y.features == ["int:both.palm.pitch"] and y.mode == "velocity"
    assert {h: f.features for h, f in y.fallback.items()} == {
        "left": ["int:left.palm.pitch"],
        "right": ["int:right.palm.pitch"],
    }
    assert all(f.mode == "velocity" and f.hands == [h] and f.quality["r2_cv"] >= 0.8 for h, f in y.fallback.items())
    schedule = Schedule(("forward", "back"))
    forward = schedule.maneuvers[0]
    # The left hand is lost for the whole move out (rest_s 1 s + move_s 3.5 s): the fastest part.
    rec = _lose(record_session(subject, schedule, seed=5), "left", forward.start_s + 1.0, forward.start_s + 4.5)
    both = record_session(subject, schedule, seed=5)
    rec = _lose(both, "left", forward.start_s + 1.0, forward.start_s + 4.5)
    t = rec.track.t_s
    lost = (t >= forward.start_s + 1.0) & (t < forward.start_s + 4.5)
    mapper = ProfileMapper(profile)
    outs = [mapper.update(rec.track.frame(i)) for i in range(len(t))]
    assert all(outs[i].one_hand == {d: "right" for d in "xyzs"} and outs[i].tracked for i in np.nonzero(lost)[0])
    assert all(o.one_hand == {} for o, k in zip(outs, lost, strict=True) if not k and o.t_s > forward.start_s + 5.0)
    # The right hand alone gives the rate both hands give on the same frames.
    rate = np.array([o.value["y"] for o in outs], dtype=float)
    two = ProfileMapper(profile)
    two_hand = np.array([two.update(both.track.frame(i)).value["y"] for i in range(len(t))], dtype=float)
    gain = float(np.sum(rate[lost] * two_hand[lost]) / np.sum(two_hand[lost] ** 2))
    assert 0.95 <= gain <= 1.05 and np.corrcoef(rate[lost], two_hand[lost])[0, 1] > 0.98, gain
    # Without the fallback the same frames hold y, and the maneuver's open-loop position misses the move.
    held = ProfileMapper(_without_fallbacks(profile))
    assert all(held.update(rec.track.frame(i)).value["y"] is None for i in np.nonzero(lost)[0])
    scores = evaluate(profile, rec)["y"]["r2"], evaluate(_without_fallbacks(profile), rec)["y"]["r2"]
    assert scores[0] >= 0.95 and scores[1] < 0.5, scores


def test_a_two_hand_position_dof_switches_to_one_hand_without_a_jump():
    subject = preset("two-hand-position").with_(dropout_per_s=0.0)
    profile = Profile("p", fit(record_session(subject, Schedule(), seed=6)))
    y = profile.dofs["y"]
    assert y.features[0] == "both.palm.z" and set(y.fallback) == {"right", "left"}
    # x has none: one palm's x cannot tell "move right" from "spread" (the palms part along x).
    assert profile.dofs["x"].features[0] == "both.palm.x" and profile.dofs["x"].fallback == {}
    schedule = Schedule(("forward", "back"))
    forward = schedule.maneuvers[0]
    # Lost from halfway through the move out to the end of the hold (rest 1 s, move 3.5 s, hold 1.5 s).
    t0, t1 = forward.start_s + 2.75, forward.start_s + 6.0
    both = record_session(subject, schedule, seed=7)
    # Today the left hand is held 15 mm further out along the sensor's z than at calibration: the
    # palms' midpoint moves 7.5 mm, the left palm 15 mm, so at 80 mm per m the left hand alone
    # reads y 0.09 m off what both hands give.
    both.track.palm_mm["left"][:, 2] += 15.0
    both.track.tips_mm["left"][:, :, 2] += 15.0
    rec = _lose(both, "right", t0, t1)
    t = rec.track.t_s
    mapper = ProfileMapper(profile)
    outs = [mapper.update(rec.track.frame(i)) for i in range(len(t))]
    value = np.array([o.value["y"] for o in outs], dtype=float)
    assert np.isfinite(value).all()
    assert all(o.one_hand.get("y") == "left" for o in outs if t0 <= o.t_s < t1)
    step = np.abs(np.diff(value))
    switch = [int(np.searchsorted(t, t0)) - 1, int(np.searchsorted(t, t1)) - 1]
    ordinary = float(np.percentile(step[(t[1:] > forward.start_s + 1.0) & (t[1:] < t1)], 99))
    assert all(step[k] <= max(ordinary, 0.01 * y.range) for k in switch), (step[switch], ordinary)
    # Meanwhile the left hand alone follows what both hands give on the same frames.
    two = ProfileMapper(profile)
    two_hand = np.array([two.update(both.track.frame(i)).value["y"] for i in range(len(t))], dtype=float)
    inside = (t >= t0) & (t < t1)
    assert float(np.max(np.abs(value[inside] - two_hand[inside]))) < 0.05 * y.range


def test_a_fallback_whose_hand_the_tare_did_not_see_stays_off():
    subject = preset("rotation-velocity").with_(dropout_per_s=0.0)
    fitted = fit(record_session(subject, Schedule(), seed=4))
    # Every DoF mapped from the right hand alone, with a left-hand fallback.
    right = {d: replace(m.fallback["right"], fallback={"left": m.fallback["left"]}) for d, m in fitted.items()}
    profile = Profile("r", right)
    frames = _rest_frames("rotation-velocity")
    only_right = [HandFrame(f.t_s, f.right, None) for f in frames]
    only_left = [HandFrame(f.t_s + 1.0, None, f.left) for f in frames]
    mapper = ProfileMapper(profile)
    assert mapper.tare(only_right)  # what the mappings need is in view
    assert all(mapper.update(f).value[d] is None for f in only_left[:5] for d in "xyzs")
    assert mapper.tare(frames)  # both hands: the fallbacks are re-centred and fly
    out = mapper.update(only_left[0])
    assert out.one_hand == {d: "left" for d in "xyzs"} and all(out.value[d] is not None for d in "xyzs")
    assert not mapper.tare(only_left)  # the mappings' own hand unseen: nothing changes


def test_evaluate_gives_the_outputs_scale_against_the_target():
    subject = preset("common")
    profile = Profile("c", fit(record_session(subject, Schedule(), seed=1)))
    held = record_session(subject, Schedule(("right", "left", "up", "down")), seed=2)
    base = evaluate(profile, held)
    assert 0.85 <= base["x"]["scale"] <= 1.15 and 0.85 <= base["z"]["scale"] <= 1.15
    x = profile.dofs["x"]
    doubled = Profile("d", {**profile.dofs, "x": replace(x, weights=2 * x.weights)}, filter=profile.filter)
    ratio = evaluate(doubled, held)["x"]["scale"] / base["x"]["scale"]
    assert 1.8 <= ratio <= 2.2, ratio
    assert np.isnan(base["y"]["scale"])  # no y maneuver: nothing to scale against


def test_tare_recentres_on_the_operators_pose(common_profile: Profile):
    raised = _rest_frames(shift_mm=40.0)  # the operator rests their hand 4 cm higher today
    mapper = ProfileMapper(common_profile, smooth=False)
    before = mapper.update(raised[-1]).value["z"]
    assert before is not None and before > 0.3  # read as a climb of about 40 mm / 80 mm per m
    assert mapper.tare(raised)
    after = mapper.update(raised[-1]).value["z"]
    assert after is not None and abs(after) < 0.05
    assert not mapper.tare([HandFrame(0.0, None, None)])


def test_a_position_dof_resting_near_rest_is_followed_back_but_a_held_command_stays(common_profile: Profile):
    z = common_profile.dofs["z"]
    assert z.mode == "position" and common_profile.filter.rest_zone == 0.15 and common_profile.filter.neutral_tau_s == 5

    def after(shift_mm: float, settings: FilterSettings) -> tuple[float, float, float]:
        mapper = ProfileMapper(replace(common_profile, filter=settings), smooth=False)
        values = [mapper.update(f).value["z"] for f in _rest_frames(shift_mm=shift_mm, n=601, still=True)]  # 10 s
        assert all(v is not None for v in values)
        return values[0], values[30], values[-1]  # type: ignore[return-value]

    # 10 mm above the rest pose, about 0.12 m of z, inside the zone (15% of the 1.5 m range):
    # taken for drift and followed back with the 5 s time constant: e^-2 of it is left at 10 s.
    first, half_s, last = after(10.0, common_profile.filter)
    assert 0.08 < first < 0.2 and half_s == pytest.approx(first * np.exp(-0.1), rel=0.02)
    assert last == pytest.approx(first * np.exp(-2.0), rel=0.05)
    # 40 mm above (0.5 m, a command beyond the zone) is held as it is, and so is 10 mm without the zone.
    first, _, last = after(40.0, common_profile.filter)
    assert first > 0.3 and last == pytest.approx(first, abs=1e-9)
    first, _, last = after(10.0, FilterSettings(rest_zone=0.0))
    assert last == pytest.approx(first, abs=1e-9)


def test_leader_config_scales_by_what_calibration_showed():
    profile = Profile("v", fit(record_session(preset("right-velocity"), Schedule(), seed=1)))
    mapper = ProfileMapper(profile)
    cfg = mapper.leader_config()
    assert cfg.x.mode == "velocity" and cfg.x.gain == pytest.approx(profile.dofs["x"].rate)
    assert profile.dofs["x"].rate == pytest.approx(1.0714, abs=0.01)  # 15/8 * 2 m / 3.5 s, minimum jerk
