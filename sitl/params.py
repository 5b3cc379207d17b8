"""Parameter tables of the simulated autopilots and their MAVLink value encoding.

Each flavour declares its parameters (name, MAVLink type, default, range, unit, source);
each vehicle holds its own values. PX4 sends integer parameters byte-wise in the float
field of PARAM_VALUE (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE); ArduPilot casts them
to float (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST), as the MAVLink parameter protocol
describes.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Iterable
from dataclasses import dataclass

MAV_PARAM_TYPE_INT8 = 2
MAV_PARAM_TYPE_INT16 = 4
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9


@dataclass(frozen=True)
class ParamDef:
    name: str
    kind: int  # MAV_PARAM_TYPE_*: INT8, INT16, INT32 or REAL32
    default: float
    minimum: float
    maximum: float
    unit: str
    description: str

    def __post_init__(self) -> None:
        if len(self.name) > 16:
            raise ValueError(f"parameter name longer than 16 characters: {self.name}")


def encode_value(kind: int, value: float, bytewise: bool) -> float:
    """The float that goes into PARAM_VALUE.param_value."""
    if kind == MAV_PARAM_TYPE_REAL32:
        return float(value)
    if bytewise:
        return float(struct.unpack("<f", struct.pack("<i", round(value)))[0])
    return float(round(value))


def decode_value(kind: int, raw: float, bytewise: bool) -> float:
    """The parameter value carried by a PARAM_SET.param_value float."""
    if kind == MAV_PARAM_TYPE_REAL32:
        return float(raw)
    if bytewise:
        return float(struct.unpack("<i", struct.pack("<f", raw))[0])
    return float(round(raw)) if math.isfinite(raw) else math.nan


class ParamTable:
    """One vehicle's parameter values; ``on_change`` is told of every accepted set."""

    def __init__(self, defs: Iterable[ParamDef], bytewise: bool) -> None:
        self.defs = tuple(defs)
        self.bytewise = bytewise
        self._index = {d.name: i for i, d in enumerate(self.defs)}
        self._values = [d.default for d in self.defs]
        self.on_change: Callable[[str, float], None] | None = None

    def __len__(self) -> int:
        return len(self.defs)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __getitem__(self, name: str) -> float:
        return self._values[self._index[name]]

    def index_of(self, name: str) -> int:
        return self._index[name]

    def by_index(self, index: int) -> tuple[ParamDef, float]:
        return self.defs[index], self._values[index]

    def by_name(self, name: str) -> tuple[int, ParamDef, float] | None:
        i = self._index.get(name)
        if i is None:
            return None
        return i, self.defs[i], self._values[i]

    def set(self, name: str, value: float) -> bool:
        """Set a value if it is finite and within range; returns whether it was accepted."""
        i = self._index.get(name)
        if i is None or not math.isfinite(value):
            return False
        d = self.defs[i]
        if not d.minimum <= value <= d.maximum:
            return False
        if d.kind != MAV_PARAM_TYPE_REAL32:
            value = float(round(value))
        self._values[i] = value
        if self.on_change is not None:
            self.on_change(name, value)
        return True

    def wire_value(self, index: int) -> float:
        d = self.defs[index]
        return encode_value(d.kind, self._values[index], self.bytewise)

    def decode(self, name: str, raw: float) -> float:
        i = self._index[name]
        return decode_value(self.defs[i].kind, raw, self.bytewise)
