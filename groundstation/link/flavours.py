"""What differs between autopilots on the wire: mode numbers and names, parameter encoding.

PX4: custom_mode = main << 16 | sub << 24 (src/modules/commander/px4_custom_mode.h).
ArduCopter: custom_mode is the mode number (ArduCopter/mode.h). PX4 sends integer parameters
byte-wise in PARAM_VALUE's float; ArduPilot casts them. (Byte-wise values beyond +-2**22 whose
bit pattern is a signalling NaN do not survive Python's float conversion; no PX4 parameter
uses that range.)
"""

from __future__ import annotations

import struct

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_AUTOPILOT_INVALID = 8

PX4_MODES: dict[str, tuple[int, int]] = {
    "MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "READY": (4, 1), "TAKEOFF": (4, 2),
    "HOLD": (4, 3), "MISSION": (4, 4), "RTL": (4, 5), "LAND": (4, 6), "ACRO": (5, 0),
    "OFFBOARD": (6, 0), "STABILIZED": (7, 0),
}  # fmt: skip
COPTER_MODES: dict[str, int] = {
    "STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
    "CIRCLE": 7, "LAND": 9, "DRIFT": 11, "SPORT": 13, "FLIP": 14, "AUTOTUNE": 15, "POSHOLD": 16,
    "BRAKE": 17, "THROW": 18, "AVOID_ADSB": 19, "GUIDED_NOGPS": 20, "SMART_RTL": 21,
}  # fmt: skip
_PX4_BY_VALUE = {v: k for k, v in PX4_MODES.items()}
_COPTER_BY_VALUE = {v: k for k, v in COPTER_MODES.items()}

# Generic intentions and the mode each flavour uses for them.
INTENT = {
    "px4": {"external": "OFFBOARD", "hold": "HOLD", "land": "LAND", "rtl": "RTL", "takeoff": "TAKEOFF"},
    "ardupilot": {"external": "GUIDED", "hold": "BRAKE", "land": "LAND", "rtl": "RTL", "takeoff": "GUIDED"},
}


def flavour_of(autopilot: int) -> str:
    if autopilot == MAV_AUTOPILOT_PX4:
        return "px4"
    if autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return "ardupilot"
    return "other"


def mode_name(flavour: str, base_mode: int, custom_mode: int) -> str:
    if not base_mode & 1:  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        return "UNKNOWN"
    if flavour == "px4":
        return _PX4_BY_VALUE.get(((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF), f"PX4:{custom_mode:#x}")
    if flavour == "ardupilot":
        return _COPTER_BY_VALUE.get(custom_mode, f"MODE{custom_mode}")
    return f"CUSTOM:{custom_mode}"


def mode_params(flavour: str, name: str) -> tuple[float, float, float]:
    """DO_SET_MODE param1..3 for a mode name (or a generic intention: external, hold, ...)."""
    name = INTENT.get(flavour, {}).get(name, name).upper()
    if flavour == "px4" and name in PX4_MODES:
        main, sub = PX4_MODES[name]
        return 1.0, float(main), float(sub)
    if flavour == "ardupilot" and name in COPTER_MODES:
        return 1.0, float(COPTER_MODES[name]), 0.0
    raise ValueError(f"mode {name!r} is not a {flavour} mode")


def resolve_mode(flavour: str, name: str) -> str:
    return INTENT.get(flavour, {}).get(name, name).upper()


def encode_param(flavour: str, param_type: int, value: float) -> float:
    if param_type == 9:  # MAV_PARAM_TYPE_REAL32
        return float(value)
    if flavour == "px4":
        return float(struct.unpack("<f", struct.pack("<i", round(value)))[0])
    return float(round(value))


def decode_param(flavour: str, param_type: int, raw: float) -> float:
    if param_type == 9:
        return float(raw)
    if flavour == "px4":
        return float(struct.unpack("<i", struct.pack("<f", raw))[0])
    return float(raw)
