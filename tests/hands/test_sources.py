"""The source interface: replay, the live synthetic operator, the gamepad mapping, gs inputs, and
a calibration replayed from its own recording giving the same profile."""

from __future__ import annotations

import asyncio
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from groundstation.calibration.fit import fit
from groundstation.calibration.schedule import Schedule
from groundstation.calibration.session import Session, SyntheticSource
from groundstation.hands.frame import HandFrame
from groundstation.hands.sources.gamepad import AxisMap, GamepadMapping, GamepadSource, MappingError
from groundstation.hands.sources.live_synthetic import SyntheticLiveSource
from groundstation.hands.sources.replay import ReplaySource
from groundstation.hands.sources.synthetic import preset, record_session


def test_calibrating_from_a_replay_of_a_session_gives_the_same_profile(tmp_path: Path):
    first = Session(SyntheticSource(preset("rotation-velocity"), seed=3), tmp_path / "a.jsonl.gz", {}, speed=0)
    first.run(Schedule())
    rec_a = first.finish()
    replay = ReplaySource(tmp_path / "a.jsonl.gz")
    second = Session(replay, tmp_path / "b.jsonl.gz", {}, speed=0)
    second.run(Schedule())
    rec_b = second.finish()
    assert len(rec_b) == len(rec_a) and np.allclose(rec_b.target, rec_a.target, atol=1e-6)
    a, b = fit(rec_a), fit(rec_b)
    for d in "xyzs":
        assert a[d].mode == b[d].mode and a[d].features == b[d].features
        assert np.allclose(a[d].weights, b[d].weights, atol=1e-4)
    with pytest.raises(ValueError, match="not this session's schedule"):
        list(replay.session_frames(Schedule(("up", "down"))))


async def test_replay_plays_in_time_faster_than_real_and_loops():
    rec = record_session(preset("common", rate_hz=60.0), Schedule(("up",)), seed=1)  # 13.5 s
    src = ReplaySource(rec, speed=50.0, loop=True)
    seen: list[float] = []
    src.listeners.append(lambda s: seen.append(s.t_s))
    await src.start()
    await asyncio.sleep(0.45)  # ~22 s of recording at 50x: more than one lap
    h = src.health()
    await src.stop()
    assert len(seen) > len(rec)  # looped
    assert 50 * 60 * 0.5 < h.rate_hz < 50 * 60 * 2  # about 3000 frames per second
    assert h.tracked and h.age_s is not None and h.age_s < 0.1


async def test_live_synthetic_operator_follows_its_intent_with_its_lag():
    subject = preset("common", rate_hz=100.0).with_(noise_mm=0.0, tremor_mm=0.0, drift_mm_per_sqrt_s=0.0,
                                                      dropout_per_s=0.0, crosstalk=0.0)  # fmt: skip
    now = {"t": 0.0}

    def intent(t: float) -> tuple[np.ndarray, np.ndarray]:
        return (np.array([1.0 if t >= 1.0 else 0.0, 0, 0, 0]), np.zeros(4))  # a step right at 1 s

    src = SyntheticLiveSource(subject, intent, clock=lambda: now["t"])
    xs = []
    for k in range(300):
        now["t"] = k / 100
        src.step(now["t"])
        frame = src.latest()
        assert isinstance(frame, HandFrame) and frame.right is not None
        xs.append(frame.right.palm_mm[0])
    xs = np.array(xs) - xs[0]
    moved = int(np.argmax(xs > 40.0))
    assert moved / 100 == pytest.approx(1.0 + subject.lag_s, abs=0.02)  # reacts lag_s after the step
    assert xs[-1] == pytest.approx(80.0, abs=1.0)  # 80 mm per metre of displacement


def test_gamepad_mapping_dead_zone_invert_scale_and_buttons():
    m = GamepadMapping()
    cmd, pressed = m.apply([0.05, -1.0, 0.0, 0.55, 0.5], [True, False, False, False, False, True], t_s=2.0)
    assert cmd.x == 0.0  # inside the dead zone
    assert cmd.y == pytest.approx(1.0)  # stick forward (axis -1, inverted)
    assert cmd.spread == pytest.approx(0.5)  # (0.55 - 0.1) / 0.9: no step at the dead zone's edge
    assert cmd.z == pytest.approx(-(0.5 - 0.1) / 0.9)
    assert pressed == frozenset({"hold", "engage"}) and cmd.t_s == 2.0
    assert AxisMap(0, scale=3.0).value([0.9]) == 1.0  # clamped


def test_gamepad_mapping_from_yaml_with_one_line_errors(tmp_path: Path):
    good = tmp_path / "pad.yaml"
    good.write_text("axes:\n  x: {axis: 2, invert: true, deadzone: 0.2}\nbuttons:\n  land: 7\n")
    m = GamepadMapping.load(good)
    assert m.axes["x"] == AxisMap(2, True, 0.2, 1.0) and m.buttons == {"land": 7}
    for text, msg in (("axes:\n  w: {axis: 1}\n", "axes.w: unknown DoF"),
                      ("axes:\n  x: {axis: -1}\n", "axes.x.axis"),
                      ("axes:\n  x: {axis: 1, deadzone: 1.5}\n", "axes.x.deadzone"),
                      ("buttons:\n  fly: 1\n", "buttons.fly: unknown command"),
                      ("[1, 2]\n", "expected a mapping")):  # fmt: skip
        bad = tmp_path / "bad.yaml"
        bad.write_text(text)
        with pytest.raises(MappingError, match=msg) as err:
            GamepadMapping.load(bad)
        assert str(err.value).startswith(str(bad))


def test_gamepad_without_pygame_or_a_stick_says_why():
    avail = GamepadSource.availability()
    assert not avail.ok or "joysticks" in avail.reason
    if not avail.ok:
        assert "pygame" in avail.reason


def test_gs_inputs_is_an_honest_table():
    out = subprocess.run([sys.executable, "-m", "groundstation.cli", "inputs"], capture_output=True, text=True,
                         timeout=60)  # fmt: skip
    assert out.returncode == 0, out.stderr
    rows = {line.split()[0]: line for line in out.stdout.splitlines()[1:]}
    assert set(rows) == {"leap", "camera", "gamepad", "replay", "synthetic"}
    assert " available " in rows["replay"] and " available " in rows["synthetic"]
    for name in ("leap", "camera", "gamepad"):
        assert (" available " in rows[name]) or ("unavailable" in rows[name] and ":" in rows[name])
