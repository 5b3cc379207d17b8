"""The kinematic variables against hand-computed values, and their invariants under any rotation."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from groundstation.hands.features import (
    FEATURE_INDEX,
    FEATURE_NAMES,
    features,
    grasp_mm,
    hand_feature_names,
    palm_angles_deg,
    tips_in_palm_frame,
)  # fmt: skip
from groundstation.hands.frame import Hand, HandFrame, HandTrack

TIPS_PALM = np.array([[-55.0, -10, -30], [-25, -5, -85], [0, -5, -92], [22, -5, -85], [42, -5, -68]])


def _hand(palm, rot: Rotation, tips_palm=TIPS_PALM) -> Hand:
    tips = np.asarray(palm) + rot.apply(tips_palm)
    q = rot.as_quat(scalar_first=True)
    return Hand(tuple(palm), tuple(q), tuple(tuple(t) for t in tips))


def test_names_follow_the_contract():
    names = hand_feature_names("right")
    assert len(names) == 22
    assert names[:6] == ["right.palm.x", "right.palm.y", "right.palm.z", "right.palm.roll", "right.palm.pitch",
                         "right.palm.yaw"]  # fmt: skip
    assert "right.thumb.x" in names and "right.pinky.z" in names and names[-1] == "right.grasp"
    assert len(FEATURE_NAMES) == 44 + 7 and len(set(FEATURE_NAMES)) == len(FEATURE_NAMES)


def test_identity_palm_gives_tips_minus_palm_and_zero_angles():
    palm = (10.0, 200.0, -30.0)
    frame = HandFrame(0.0, right=_hand(palm, Rotation.identity()))
    x = features(HandTrack.from_frames([frame]))[0]
    assert np.allclose(x[[FEATURE_INDEX[f"right.palm.{a}"] for a in "xyz"]], palm)
    assert np.allclose(x[[FEATURE_INDEX[f"right.palm.{a}"] for a in ("roll", "pitch", "yaw")]], 0.0, atol=1e-9)
    assert np.allclose(x[FEATURE_INDEX["right.index.x"] : FEATURE_INDEX["right.index.z"] + 1], [-25, -5, -85])
    assert np.isnan(x[FEATURE_INDEX["left.palm.x"]]) and np.isnan(x[FEATURE_INDEX["both.palm_gap"]])


def test_grasp_is_the_mean_of_the_ten_pairwise_distances():
    tips = np.array([[[0.0, 0, 0], [10, 0, 0], [20, 0, 0], [30, 0, 0], [40, 0, 0]]])
    # Pairs at distances 10 (4 pairs), 20 (3), 30 (2), 40 (1): (40 + 60 + 60 + 40) / 10 = 20 mm.
    assert grasp_mm(tips)[0] == 20.0


def test_rotation_into_the_palm_frame_by_hand():
    # Palm yawed 90 degrees about the sensor's y (up): a fingertip 80 mm along the palm's -z
    # (forward) sits 80 mm along the sensor's -x.
    rot = Rotation.from_euler("y", 90, degrees=True)
    palm = np.array([[0.0, 100.0, 0.0]])
    tip = palm[:, None, :] + np.array([[[-80.0, 0.0, 0.0]]])
    rel = tips_in_palm_frame(palm, rot.as_quat(scalar_first=True)[None], tip)
    assert np.allclose(rel[0, 0], [0.0, 0.0, -80.0], atol=1e-9)


def test_each_angle_name_carries_a_single_axis_rotation():
    for axis, name in (("z", 0), ("x", 1), ("y", 2)):
        q = Rotation.from_euler(axis, 35, degrees=True).as_quat(scalar_first=True)
        angles = palm_angles_deg(q[None])[0]
        expected = np.zeros(3)
        expected[name] = 35.0
        assert np.allclose(angles, expected, atol=1e-9), (axis, angles)


def test_two_hand_variables():
    right = _hand((120.0, 200.0, 0.0), Rotation.from_euler("z", 20, degrees=True))
    left = _hand((-80.0, 200.0, 0.0), Rotation.from_euler("z", -10, degrees=True))
    x = features(HandTrack.from_frames([HandFrame(0.0, right, left)]))[0]
    assert np.isclose(x[FEATURE_INDEX["both.palm_gap"]], 200.0)
    assert np.isclose(x[FEATURE_INDEX["both.palm.x"]], 20.0)
    assert np.isclose(x[FEATURE_INDEX["both.palm.roll"]], 5.0)


quats = st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 0.1)


@settings(max_examples=60, deadline=None)
@given(q=quats, palm=st.lists(st.floats(-300, 300), min_size=3, max_size=3), right_present=st.booleans(),
       left_present=st.booleans())  # fmt: skip
def test_any_rotation_and_any_missing_hand(q, palm, right_present, left_present):
    rot = Rotation.from_quat(np.array(q) / np.linalg.norm(q), scalar_first=True)
    hand = _hand(palm, rot)
    frame = HandFrame(0.0, hand if right_present else None, hand if left_present else None)
    x = features(HandTrack.from_frames([frame]))[0]
    for side, present in (("right", right_present), ("left", left_present)):
        cols = [FEATURE_INDEX[n] for n in hand_feature_names(side)]
        if not present:
            assert np.isnan(x[cols]).all()
            continue
        # Fingertips come back in the palm frame whatever the palm's orientation; grasp is rotation-invariant.
        tips = x[cols[6:21]].reshape(5, 3)
        assert np.allclose(tips, TIPS_PALM, atol=1e-6)
        assert np.isclose(x[cols[21]], grasp_mm(TIPS_PALM[None])[0])
        # The angles describe the same rotation.
        roll, pitch, yaw = x[cols[3:6]]
        back = Rotation.from_euler("YXZ", [yaw, pitch, roll], degrees=True)
        assert (back.inv() * rot).magnitude() < 1e-6
    assert np.isnan(x[FEATURE_INDEX["both.palm_gap"]]) != (right_present and left_present)
