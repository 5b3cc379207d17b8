"""The kinematic variables of the calibration, named as in ``contracts/features-and-profiles.md``.

Per hand, 22 variables (the reference paper's set, section "Acquisition of hand motion"):

- ``{hand}.palm.x|y|z``: palm centre, mm, sensor frame.
- ``{hand}.palm.roll|pitch|yaw``: palm rotation, degrees, as intrinsic Tait-Bryan angles in
  the order yaw (about the sensor's y, up), pitch (about x), roll (about z). For a rotation
  about one sensor axis the matching name carries the whole angle and the others stay 0.
- ``{hand}.{finger}.x|y|z``: fingertip relative to the palm, rotated into the palm frame, mm.
  The paper writes p_F' = q_P (p_F - p_P); with the contract's quaternion (palm frame ->
  sensor frame) the rotation into the palm frame is its inverse, which is what is applied.
- ``{hand}.grasp``: the grasp factor, mean of the 10 pairwise fingertip distances, mm.

Derived two-hand variables (this project's additions, same naming style):

- ``both.palm.x|y|z``: midpoint of the two palms, mm (double-handed position control).
- ``both.palm.roll|pitch|yaw``: mean of the two palms' angles, degrees (double-handed
  velocity control through palm rotation).
- ``both.palm_gap``: distance between the two palms, mm (two-palm proximity for spread).

They exist only in frames where both hands are tracked. Absent hands give NaN.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from groundstation.hands.frame import FINGERS, HANDS, HandTrack

AXES = ("x", "y", "z")
ANGLES = ("roll", "pitch", "yaw")


def hand_feature_names(hand: str) -> list[str]:
    names = [f"{hand}.palm.{a}" for a in AXES] + [f"{hand}.palm.{a}" for a in ANGLES]
    names += [f"{hand}.{f}.{a}" for f in FINGERS for a in AXES]
    names.append(f"{hand}.grasp")
    return names


BOTH_NAMES = [f"both.palm.{a}" for a in AXES + ANGLES] + ["both.palm_gap"]
FEATURE_NAMES: list[str] = [n for h in HANDS for n in hand_feature_names(h)] + BOTH_NAMES
FEATURE_INDEX = {n: i for i, n in enumerate(FEATURE_NAMES)}
_PAIRS = np.array([(i, j) for i in range(5) for j in range(i + 1, 5)])


def palm_angles_deg(quat_wxyz: np.ndarray) -> np.ndarray:
    """(n, 4) quaternions -> (n, 3) [roll, pitch, yaw] in degrees (see the module docstring)."""
    yaw_pitch_roll = Rotation.from_quat(quat_wxyz, scalar_first=True).as_euler("YXZ", degrees=True)
    return yaw_pitch_roll[:, ::-1]


def tips_in_palm_frame(palm_mm: np.ndarray, quat_wxyz: np.ndarray, tips_mm: np.ndarray) -> np.ndarray:
    """(n, 3), (n, 4), (n, 5, 3) -> (n, 5, 3): R_palm^T (p_tip - p_palm)."""
    rel = tips_mm - palm_mm[:, None, :]
    rot = Rotation.from_quat(quat_wxyz, scalar_first=True).as_matrix()  # (n, 3, 3) palm -> sensor
    return np.einsum("nji,nkj->nki", rot, rel)


def grasp_mm(tips_mm: np.ndarray) -> np.ndarray:
    """(n, 5, 3) -> (n,): mean pairwise fingertip distance (the paper's grasp factor g)."""
    d = tips_mm[:, _PAIRS[:, 0]] - tips_mm[:, _PAIRS[:, 1]]
    return np.linalg.norm(d, axis=2).mean(axis=1)


def hand_features(track: HandTrack, hand: str) -> np.ndarray:
    """(n, 22) for one hand, NaN rows where it is absent."""
    n = len(track)
    out = np.full((n, 22), np.nan)
    ok = track.present[hand]
    if not ok.any():
        return out
    palm, quat, tips = track.palm_mm[hand][ok], track.quat_wxyz[hand][ok], track.tips_mm[hand][ok]
    out[ok, 0:3] = palm
    out[ok, 3:6] = palm_angles_deg(quat)
    out[ok, 6:21] = tips_in_palm_frame(palm, quat, tips).reshape(-1, 15)
    out[ok, 21] = grasp_mm(tips)
    return out


def features(track: HandTrack) -> np.ndarray:
    """(n, len(FEATURE_NAMES)) kinematic variables of every frame."""
    right, left = hand_features(track, "right"), hand_features(track, "left")
    both = np.empty((len(track), 7))
    both[:, 0:6] = (right[:, 0:6] + left[:, 0:6]) / 2
    both[:, 6] = np.linalg.norm(right[:, 0:3] - left[:, 0:3], axis=1)
    return np.hstack([right, left, both])


def family(name: str) -> tuple[str, str]:
    """(hands, kind) of a feature name: hands is right/left/both, kind palm_position,
    palm_rotation or fingers. ``int:`` integrals belong to the family of their variable."""
    base = name.removeprefix("int:")
    hand, _, rest = base.partition(".")
    if rest.startswith("palm.") and rest.split(".")[1] in ANGLES:
        return hand, "palm_rotation"
    if rest.startswith("palm"):
        return hand, "palm_position"
    return hand, "fingers"
