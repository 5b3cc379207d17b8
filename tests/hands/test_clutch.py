"""The clutch and the hand pilot: hold while released, bumpless engage, hold when stale."""

from __future__ import annotations

import numpy as np
import pytest

from groundstation.calibration.mapping import ProfileMapper
from groundstation.calibration.profile import find_profile, load_profile
from groundstation.flight.hand_pilot import HandPilot
from groundstation.hands.clutch import Clutch
from groundstation.hands.frame import Hand, HandFrame
from groundstation.hands.sources.live_synthetic import SyntheticLiveSource
from groundstation.hands.sources.synthetic import preset
from groundstation.swarm.leader import LeaderCommander

OPEN = ((-55.0, 190, 20), (-25, 195, -65), (0, 195, -72), (22, 195, -65), (42, 195, -48))


def _left(pinch_mm: float) -> Hand:
    tips = list(OPEN)
    tips[1] = (tips[0][0] + pinch_mm, tips[0][1], tips[0][2])  # index tip pinch_mm from the thumb tip
    return Hand((-110.0, 220.0, 20.0), (1.0, 0.0, 0.0, 0.0), tuple(tips))


def test_pinch_clutch_has_hysteresis_and_releases_when_the_hand_is_lost():
    c = Clutch("pinch")
    states = [c.update(HandFrame(0.0, None, _left(d))) for d in (60, 35, 25, 40, 44, 50, 20)]
    assert [s[0] for s in states] == [False, False, True, True, True, False, True]
    assert [s[1] for s in states] == [False, False, True, False, False, False, True]
    assert c.update(HandFrame(0.0, None, None)) == (False, False)
    with pytest.raises(ValueError):
        Clutch("wave")


@pytest.fixture
def pilot_setup():
    profile = load_profile(find_profile("example", __import__("pathlib").Path("/nonexistent")))
    mapper = ProfileMapper(profile)
    commander = LeaderCommander(mapper.leader_config(), np.zeros(3))
    subject = preset("common").with_(noise_mm=0.3, tremor_mm=0.0, drift_mm_per_sqrt_s=0.0, dropout_per_s=0.0)
    intent = {"disp": np.array([1.0, 0.5, 0.0, 0.0])}  # hand held far from its calibration pose
    now = {"t": 0.0}
    src = SyntheticLiveSource(subject, lambda t: (intent["disp"].copy(), np.zeros(4)), clock=lambda: now["t"])
    clutch = Clutch("key")
    pilot = HandPilot(src, mapper, clutch, commander)
    return src, pilot, clutch, commander, intent, now


def _run(src, pilot, commander, now, seconds: float):
    cmds = []
    for _ in range(int(seconds * 60)):
        now["t"] += 1 / 60
        src.step(now["t"])
        cmd = pilot(now["t"])
        cmds.append(cmd)
        if cmd is not None and not cmd.hold:  # as the control loop: a hold keeps the reference
            commander.update(cmd, 1 / 60)
    return cmds


def test_engage_is_bumpless_and_release_holds(pilot_setup):
    src, pilot, clutch, commander, intent, now = pilot_setup
    commander.target = np.array([3.0, -2.0, 0.0])  # the swarm's reference is somewhere else already
    # Released on a visible hand: hold commands (the reference stays), never a motion.
    assert all(c is not None and c.hold for c in _run(src, pilot, commander, now, 1.0))
    clutch.key_held = True
    _run(src, pilot, commander, now, 1.0)
    assert pilot.engages == 1
    assert np.linalg.norm(commander.target - [3.0, -2.0, 0.0]) < 0.1  # no jump to where the hand maps
    intent["disp"] = intent["disp"] + [0.5, 0.0, 0.0, 0.0]  # the hand moves 40 mm right
    _run(src, pilot, commander, now, 1.5)
    assert commander.target[0] == pytest.approx(3.5, abs=0.1)  # the swarm follows the motion, not the pose
    clutch.key_held = False
    placed = commander.target.copy()
    assert all(c is not None and c.hold for c in _run(src, pilot, commander, now, 0.5))
    assert np.allclose(commander.target, placed)  # let go of: the reference stays where the hand left it
    assert pilot(now["t"] + 1.0) is None  # stale: no command at all (the loop's dead-man holds)
    src.publish(HandFrame(now["t"], None, None))
    assert pilot(now["t"]) is None  # no hand in view: no command either


def test_stale_frames_give_no_command(pilot_setup):
    src, pilot, clutch, commander, _, now = pilot_setup
    clutch.key_held = True
    _run(src, pilot, commander, now, 0.5)
    assert pilot(now["t"]) is not None
    assert pilot(now["t"] + 0.3) is None  # newer than 0.25 s or nothing
