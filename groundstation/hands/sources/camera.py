"""A webcam through MediaPipe Hands: 21 image landmarks per hand -> a hand in the sensor frame.

Needs the optional extra ``camera`` (OpenCV and mediapipe 0.10.21, the last release whose wheel
ships the hand model for ``mp.solutions.hands``). The frame is mirrored before MediaPipe (a
selfie view, which is what its handedness labels assume), so image x grows to the operator's
right.

The mapping (:func:`landmarks_to_hand`), with the camera facing the operator:

- Depth from hand scale: the landmarks' normalised coordinates (MediaPipe's z is relative to
  the wrist, in roughly the units of x) give the palm's shape in pixels; the mean ratio of
  three palm distances (wrist-index MCP, wrist-pinky MCP, index MCP-pinky MCP) to those of a
  nominal adult hand (:data:`PALM_TEMPLATE_MM`) gives millimetres per pixel, and with the focal
  length the distance from the camera, refined with each landmark's own depth (perspective). A
  hand 10% larger than nominal reads 10% closer to the camera (and 10% larger than it is).
- Sensor frame (the recording contract's axes): x to the operator's right, y up, z toward the
  operator (away from the camera), origin at the camera, mm. Hands therefore sit at z of a
  few hundred mm, where a LEAP reports them near its own origin: profiles are per source.
- Palm centre: mean of the wrist and the four finger MCPs (landmarks 0, 5, 9, 13, 17).
- Palm frame: normal from the wrist, index MCP (5) and pinky MCP (17) by the right-hand rule
  (mirrored for a left hand, so the normal leaves the palm for both), direction from the wrist
  to the middle MCP (9); the rotation's columns are normal x direction, -normal, -direction.
- Fingertips: landmarks 4, 8, 12, 16, 20 (thumb to pinky).

Limits: one camera sees no true depth, so the scale assumption and MediaPipe's relative z set
the accuracy of z and of rotations out of the image plane; a hand edge-on to the camera has a
poorly defined normal; tracking confidence is the handedness score.
"""

from __future__ import annotations

import asyncio
import glob
import importlib.metadata
import importlib.util
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from groundstation.clock import Clock
from groundstation.hands.filter import HandFilterSettings
from groundstation.hands.frame import Hand, HandFrame
from groundstation.hands.sources.base import Availability, HandSource

WRIST, INDEX_MCP, MIDDLE_MCP, RING_MCP, PINKY_MCP = 0, 5, 9, 13, 17
TIPS = (4, 8, 12, 16, 20)
# A nominal adult right hand in its palm frame (x right, y out of the back, fingers -z, the
# middle finger's MCP straight ahead of the wrist, as the palm direction is defined), mm.
PALM_TEMPLATE_MM = {
    WRIST: (0.0, 0.0, 45.0), INDEX_MCP: (-24.0, 0.0, -45.0), MIDDLE_MCP: (0.0, 0.0, -50.0),
    RING_MCP: (20.0, 0.0, -47.0), PINKY_MCP: (38.0, 0.0, -40.0),
}  # fmt: skip
SCALE_PAIRS = ((WRIST, INDEX_MCP), (WRIST, PINKY_MCP), (INDEX_MCP, PINKY_MCP))
PINNED_MEDIAPIPE = "0.10.21"
CAMERA_FILTER = HandFilterSettings(min_cutoff_hz=1.0, beta=0.02)  # a webcam is noisier than a LEAP: smooth more


@dataclass(frozen=True)
class CameraModel:
    width_px: int = 1280
    height_px: int = 720
    hfov_deg: float = 70.0  # a typical laptop webcam

    @property
    def focal_px(self) -> float:
        return self.width_px / 2 / math.tan(math.radians(self.hfov_deg) / 2)


def _template_length(a: int, b: int) -> float:
    return float(np.linalg.norm(np.subtract(PALM_TEMPLATE_MM[a], PALM_TEMPLATE_MM[b])))


def landmarks_to_hand(landmarks: np.ndarray, side: str, camera: CameraModel,
                      confidence: float | None = None) -> Hand:  # fmt: skip
    """(21, 3) MediaPipe normalised landmarks of a mirrored image -> a Hand (see the module)."""
    lm = np.asarray(landmarks, dtype=float)
    W, H, f = camera.width_px, camera.height_px, camera.focal_px
    shape_px = lm * [W, H, W]

    def points(depth: float) -> np.ndarray:
        """Landmarks in the sensor frame for a wrist ``depth`` mm from the camera (perspective:
        each landmark's lateral offset scales with its own depth)."""
        z = depth + shape_px[:, 2] * depth / f
        return np.column_stack([(shape_px[:, 0] - W / 2) * z / f, -(shape_px[:, 1] - H / 2) * z / f, z])

    # First guess from the palm's size in pixels, then refine: reconstructed lengths grow with
    # the assumed depth, so scale the depth until the palm has the template's size.
    depth = f * float(np.mean([_template_length(a, b) / np.linalg.norm(shape_px[a] - shape_px[b])
                               for a, b in SCALE_PAIRS]))  # fmt: skip
    for _ in range(4):
        pts = points(depth)
        depth *= float(np.mean([_template_length(a, b) / np.linalg.norm(pts[a] - pts[b]) for a, b in SCALE_PAIRS]))
    pts = points(depth)
    palm = pts[[WRIST, INDEX_MCP, MIDDLE_MCP, RING_MCP, PINKY_MCP]].mean(axis=0)
    a, b = pts[INDEX_MCP] - pts[WRIST], pts[PINKY_MCP] - pts[WRIST]
    normal = np.cross(a, b) if side == "right" else np.cross(b, a)
    direction = pts[MIDDLE_MCP] - pts[WRIST]
    n = normal / np.linalg.norm(normal)
    d = direction - (direction @ n) * n
    d /= np.linalg.norm(d)
    rot = Rotation.from_matrix(np.column_stack([np.cross(n, d), -n, -d]))
    return Hand(tuple(palm), tuple(rot.as_quat(scalar_first=True)), tuple(tuple(pts[i]) for i in TIPS), confidence)


class CameraSource(HandSource):
    name = "camera"

    def __init__(self, device: int = 0, camera: CameraModel | None = None,
                 clock: Clock | Callable[[], float] = time.monotonic,
                 filter_settings: HandFilterSettings | None = CAMERA_FILTER) -> None:  # fmt: skip
        super().__init__(clock, filter_settings)
        self.device = device
        self.camera = camera or CameraModel()
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    @classmethod
    def availability(cls) -> Availability:
        missing = [m for m in ("cv2", "mediapipe") if importlib.util.find_spec(m) is None]
        if missing:
            return Availability(False, f"{' and '.join(missing)} not installed: pip install 'gs[camera]'")
        version = importlib.metadata.version("mediapipe")
        if tuple(int(p) for p in version.split(".")[:3] if p.isdigit()) > (0, 10, 21):
            return Availability(False, f"mediapipe {version} ships no hand model in its wheel; "
                                       f"pip install mediapipe=={PINNED_MEDIAPIPE}")  # fmt: skip
        cams = sorted(glob.glob("/dev/video*"))
        if not cams:
            return Availability(False, "no camera found (/dev/video*)")
        return Availability(True, f"mediapipe {version}; cameras: {', '.join(cams)}")

    async def start(self) -> None:
        avail = self.availability()
        if not avail.ok:
            raise RuntimeError(avail.reason)
        self._loop = asyncio.get_running_loop()
        await super().start()
        self._thread = threading.Thread(target=self._capture, name="camera", daemon=True)
        self._thread.start()

    async def stop(self) -> None:
        await super().stop()
        if self._thread is not None:
            await asyncio.to_thread(self._thread.join, 2.0)

    def _capture(self) -> None:
        import cv2
        import mediapipe as mp

        cap = cv2.VideoCapture(self.device)
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.camera.width_px)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.camera.height_px)
        if not cap.isOpened():
            self.error = f"cannot open camera {self.device}"
            return
        hands = mp.solutions.hands.Hands(max_num_hands=2, model_complexity=1, min_detection_confidence=0.6,
                                         min_tracking_confidence=0.5)  # fmt: skip
        try:
            while self.running:
                ok, image = cap.read()
                if not ok:
                    self.error = "camera read failed"
                    time.sleep(0.05)
                    continue
                t = self.clock()
                result = hands.process(cv2.cvtColor(cv2.flip(image, 1), cv2.COLOR_BGR2RGB))
                frame = self._frame(result, t)
                if self._loop is not None:
                    self._loop.call_soon_threadsafe(self.publish, frame)
        finally:
            hands.close()
            cap.release()

    def _frame(self, result: Any, t: float) -> HandFrame:
        found: dict[str, Hand] = {}
        for lms, handed in zip(result.multi_hand_landmarks or [], result.multi_handedness or [], strict=False):
            label = handed.classification[0]
            side = "left" if label.label == "Left" else "right"
            arr = np.array([(p.x, p.y, p.z) for p in lms.landmark])
            found.setdefault(side, landmarks_to_hand(arr, side, self.camera, float(label.score)))
        return HandFrame(t, found.get("right"), found.get("left"))
