"""LEAP tracking events to hand frames, from fixtures built on LeapC's documented LEAP_HAND layout
(palm: position, normal, direction; digits thumb..pinky, each distal bone's next_joint; type
eLeapHandType_Left = 0 / eLeapHandType_Right = 1; confidence)."""

from __future__ import annotations

import asyncio
import enum
from types import SimpleNamespace as NS

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from groundstation.hands.features import FEATURE_INDEX, features
from groundstation.hands.frame import HandTrack
from groundstation.hands.sources.leap import INSTALL_HINT, LeapSource, leap_frame, palm_rotation


class HandType(enum.Enum):  # as the bindings' enum
    Left = 0
    Right = 1


def V(x: float, y: float, z: float) -> NS:
    return NS(x=x, y=y, z=z)


def leap_hand(side: str, palm, rot: Rotation, confidence: float = 0.9) -> NS:
    """A LEAP_HAND whose palm frame is ``rot`` (palm-frame vectors to the sensor frame)."""
    normal = rot.apply([0.0, -1.0, 0.0])  # out of the palm: -y of the palm frame
    direction = rot.apply([0.0, 0.0, -1.0])  # wrist to fingers: -z of the palm frame
    tips_palm = [(-55, -10, -30), (-25, -5, -85), (0, -5, -92), (22, -5, -85), (42, -5, -68)]
    tips = [np.asarray(palm) + rot.apply(t) for t in tips_palm]
    digits = [NS(distal=NS(next_joint=V(*t))) for t in tips]
    return NS(type=HandType.Left if side == "left" else HandType.Right, confidence=confidence,
              palm=NS(position=V(*palm), normal=V(*normal), direction=V(*direction),
                      orientation=NS(x=0, y=0, z=0, w=1)), digits=digits)  # fmt: skip


def test_flat_palm_down_pointing_away_is_the_identity():
    r = palm_rotation(np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, -1.0]))
    assert np.allclose(r.as_matrix(), np.eye(3))


@pytest.mark.parametrize("side", ["left", "right"])
def test_a_tracking_event_becomes_a_frame_with_the_palm_frame_and_tips(side: str):
    rot = Rotation.from_euler("YXZ", [20, -15, 30], degrees=True)
    frame = leap_frame([leap_hand(side, (40.0, 220.0, -10.0), rot)], t_s=1.5)
    hand = frame.hand(side)
    other = frame.hand("left" if side == "right" else "right")
    assert hand is not None and other is None and frame.t_s == 1.5
    assert np.allclose(hand.palm_mm, (40.0, 220.0, -10.0))
    got = Rotation.from_quat(hand.quat_wxyz, scalar_first=True)
    assert (got.inv() * rot).magnitude() < 1e-9
    x = features(HandTrack.from_frames([frame]))[0]
    assert np.allclose(x[FEATURE_INDEX[f"{side}.palm.yaw"]], 20, atol=1e-6)
    assert np.allclose(x[FEATURE_INDEX[f"{side}.palm.pitch"]], -15, atol=1e-6)
    assert np.allclose(x[FEATURE_INDEX[f"{side}.palm.roll"]], 30, atol=1e-6)
    assert np.allclose(x[FEATURE_INDEX[f"{side}.index.x"] : FEATURE_INDEX[f"{side}.index.z"] + 1], (-25, -5, -85))
    assert hand.confidence == pytest.approx(0.9)


def test_listener_events_lost_hands_and_reconnection():
    src = LeapSource(clock=lambda: 10.0, filter_settings=None)
    rot = Rotation.identity()
    both = NS(hands=[leap_hand("right", (100, 200, 0), rot), leap_hand("left", (-100, 200, 0), rot)])
    src.on_connection_event(None)
    src.on_tracking_event(both)
    assert src.health().tracked == ("right", "left")
    src.on_tracking_event(NS(hands=[leap_hand("left", (-100, 200, 0), rot)]))  # the right hand is lost
    latest = src.latest()
    assert latest is not None and latest.right is None and latest.left is not None
    src.on_connection_lost_event(None)
    assert src.health().error == "connection to the Ultraleap service lost"
    src.on_connection_event(None)
    assert src.health().error is None
    src.on_tracking_event(both)
    assert src.health().tracked == ("right", "left")


def test_without_the_bindings_it_says_how_to_install_them():
    avail = LeapSource.availability()
    try:
        import leap  # noqa: F401
    except ImportError:
        assert not avail.ok and avail.reason == INSTALL_HINT
        with pytest.raises(RuntimeError, match="Ultraleap Python bindings not installed"):
            asyncio.run(LeapSource().start())
    else:
        assert avail.ok
