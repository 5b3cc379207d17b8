"""MediaPipe landmarks to hands: synthetic landmark sets with known answers, projected through a
pinhole camera the way MediaPipe reports them (normalised x, y of a mirrored image; z relative
to the wrist in units of x)."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from groundstation.hands.sources.camera import (
    PALM_TEMPLATE_MM,
    TIPS,
    CameraModel,
    CameraSource,
    landmarks_to_hand,
)  # fmt: skip

CAM = CameraModel()
TIP_TEMPLATE = {4: (-60.0, -10, -20), 8: (-30, -5, -120), 12: (-8, -5, -130), 16: (12, -5, -122), 20: (30, -5, -100)}


def template(side: str) -> dict[int, np.ndarray]:
    mirror = np.array([1.0 if side == "right" else -1.0, 1, 1])
    pts = {**PALM_TEMPLATE_MM, **TIP_TEMPLATE}
    return {i: np.asarray(p) * mirror for i, p in pts.items()}


def landmarks(side: str, palm_sensor: np.ndarray, rot: Rotation, scale: float = 1.0) -> np.ndarray:
    """MediaPipe's view of a hand at ``palm_sensor`` (sensor frame, mm) with palm frame ``rot``."""
    tpl = template(side)
    centre = np.mean([tpl[i] for i in (0, 5, 9, 13, 17)], axis=0)
    lm = np.zeros((21, 3))
    W, H, f = CAM.width_px, CAM.height_px, CAM.focal_px
    sensor = {i: palm_sensor + rot.apply((p - centre) * scale) for i, p in tpl.items()}
    z_wrist = sensor[0][2]
    for i, s in sensor.items():
        # Sensor x is the operator's right = the mirrored image's right; y up = image up.
        u = W / 2 + f * s[0] / s[2]
        v = H / 2 - f * s[1] / s[2]
        lm[i] = (u / W, v / H, (s[2] - z_wrist) * f / z_wrist / W)
    return lm


@pytest.mark.parametrize("side", ["right", "left"])
@pytest.mark.parametrize("angles", [(0, 0, 0), (25, -20, 15), (-40, 10, -30)])
def test_known_hand_poses_are_recovered(side: str, angles: tuple[float, float, float]):
    rot = Rotation.from_euler("YXZ", angles, degrees=True)
    palm = np.array([60.0, -40.0, 480.0])
    hand = landmarks_to_hand(landmarks(side, palm, rot), side, CAM)
    assert np.linalg.norm(np.subtract(hand.palm_mm, palm)) < 0.02 * palm[2]  # within 2% of the range
    got = Rotation.from_quat(hand.quat_wxyz, scalar_first=True)
    assert np.degrees((got.inv() * rot).magnitude()) < 3.0
    tpl = template(side)
    centre = np.mean([tpl[i] for i in (0, 5, 9, 13, 17)], axis=0)
    for k, i in enumerate(TIPS):
        expected = palm + rot.apply(tpl[i] - centre)
        assert np.linalg.norm(np.subtract(hand.tips_mm[k], expected)) < 15.0


def test_depth_comes_from_hand_scale_so_a_bigger_hand_reads_farther():
    palm = np.array([0.0, 0.0, 500.0])
    big = landmarks_to_hand(landmarks("right", palm, Rotation.identity(), scale=1.1), "right", CAM)
    assert big.palm_mm[2] == pytest.approx(500.0 / 1.1, rel=0.02)  # the limit of a single camera


def test_camera_source_skips_with_a_reason_without_its_packages():
    avail = CameraSource.availability()
    if importlib.util.find_spec("cv2") is None or importlib.util.find_spec("mediapipe") is None:
        assert not avail.ok and "pip install 'gs[camera]'" in avail.reason
    else:
        assert avail.reason
