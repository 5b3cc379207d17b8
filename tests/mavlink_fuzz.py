"""Hypothesis strategies for hostile MAVLink input: garbage, broken frames, odd ids, bad signatures.

Frames are built byte by byte here (not with pymavlink's encoder) so a test can make exactly
the fault it wants: a wrong CRC, a length that lies, a stub, an id nobody knows, a signature
made with the wrong key. Each broken frame carries the kind of fault it has.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega
from pymavlink.dialects.v20 import common as mavlink

from sitl.udp import signing_timestamp

SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
KNOWN_IDS = frozenset(mavlink.mavlink_map) | frozenset(ardupilotmega.mavlink_map)  # the SITL's and gs's dialects


def crc(body: bytes, extra: int) -> bytes:
    c = mavlink.x25crc(body)
    c.accumulate([extra])
    return int(c.crc).to_bytes(2, "little")


def frame(
    msgid: int,
    payload: bytes,
    *,
    v1: bool = False,
    seq: int = 0,
    sysid: int = 255,
    compid: int = 190,
    extra: int | None = None,
    key: bytes | None = None,
    link_id: int = 0,
    timestamp: int | None = None,
    signature: bytes | None = None,
) -> bytes:
    """A MAVLink 1 or 2 frame; signed with ``key`` (or carrying ``signature``, 6 raw bytes) if given."""
    if extra is None:
        extra = ardupilotmega.mavlink_map[msgid].crc_extra if msgid in KNOWN_IDS else 0
    if v1:
        header = bytes([0xFE, len(payload), seq, sysid, compid, msgid & 0xFF])
        return header + payload + crc(header[1:] + payload, extra)
    signed = key is not None or signature is not None
    header = bytes([0xFD, len(payload), SIGNED if signed else 0, 0, seq, sysid, compid]) + msgid.to_bytes(3, "little")
    out = header + payload + crc(header[1:] + payload, extra)
    if signed:
        stamp = signing_timestamp() if timestamp is None else timestamp
        out += bytes([link_id]) + stamp.to_bytes(6, "little")
        out += signature if signature is not None else hashlib.sha256(bytes(key or b"") + out).digest()[:6]
    return out


def payload_of(msgid: int, raw: bytes) -> bytes:
    """``raw`` cut or zero-padded to the message's full wire size."""
    size = mavlink.mavlink_map[msgid].unpacker.size
    return (raw + bytes(size))[:size]


def arm_payload(arm: bool = True) -> bytes:
    """COMMAND_LONG 400 (arm or force-disarm) for system 1, component 1."""
    mav = mavlink.MAVLink(None)
    msg = mav.command_long_encode(1, 1, 400, 0, 1 if arm else 0, 0 if arm else 21196, 0, 0, 0, 0, 0)
    return bytes(msg.pack(mav)[10:-2])


def mode_payload() -> bytes:
    """COMMAND_LONG DO_SET_MODE to PX4 OFFBOARD / ArduPilot custom mode 6 (RTL)."""
    mav = mavlink.MAVLink(None)
    msg = mav.command_long_encode(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0)
    return bytes(msg.pack(mav)[10:-2])


@dataclass(frozen=True)
class Broken:
    data: bytes
    fault: str  # crc | length | magic | flags | truncated | garbage-signature
    original: bytes


# Message ids the vehicles and gs act on (their handlers get the random-field fuzz).
def ids_named(*names: str) -> list[int]:
    return [getattr(mavlink, f"MAVLINK_MSG_ID_{n}") for n in names]


SITL_HANDLED = ids_named(
    "HEARTBEAT", "COMMAND_LONG", "COMMAND_INT", "SET_MODE", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ",
    "PARAM_SET", "MISSION_REQUEST_LIST", "SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT",
    "TIMESYNC", "MANUAL_CONTROL", "REQUEST_DATA_STREAM",
)  # fmt: skip
GS_HANDLED = ids_named(
    "HEARTBEAT", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "ATTITUDE", "EXTENDED_SYS_STATE", "SYS_STATUS",
    "GPS_RAW_INT", "HOME_POSITION", "GPS_GLOBAL_ORIGIN", "STATUSTEXT", "COMMAND_ACK", "PARAM_VALUE", "TIMESYNC",
)  # fmt: skip


@st.composite
def broken(draw: st.DrawFn, payload: bytes, sysid: int = 255, compid: int = 190, msgid: int = 76) -> Broken:
    """A good frame of ``payload`` (v1 or v2, or v2 signed with a made-up key) with one fault.

    Every fault here is one a receiver must detect: a single changed byte is inside the
    CRC's reach (it catches every burst up to 16 bits), a stub is incomplete, a changed length
    moves the frame's end, and a made-up signature fails any key.
    """
    v1 = draw(st.booleans())
    seq = draw(st.integers(0, 255))
    good = frame(msgid, payload, v1=v1, seq=seq, sysid=sysid, compid=compid)
    fault = draw(
        st.sampled_from(["crc", "length", "magic", "truncated"] + ([] if v1 else ["flags", "garbage-signature"]))
    )
    data = bytearray(good)
    if fault == "crc":  # one byte anywhere after the length changed: header, payload or CRC
        at = draw(st.integers(2 if v1 else 4, len(data) - 1))
        data[at] ^= draw(st.integers(1, 255))
    elif fault == "length":
        data[1] = draw(st.integers(0, 255).filter(lambda n: n != len(payload)))
    elif fault == "magic":
        data[0] = draw(st.integers(0, 255).filter(lambda b: b not in (0xFD, 0xFE)))
    elif fault == "flags":  # an incompatibility flag nobody knows (CRC fixed up: only the flag is wrong)
        flags = draw(st.integers(2, 255))
        data[2] = flags
        data[-2:] = crc(bytes(data[1:-2]), mavlink.mavlink_map[msgid].crc_extra)
        if flags & SIGNED:
            data += bytes(13)
    elif fault == "truncated":
        data = data[: draw(st.integers(1, len(data) - 1))]
    else:  # signed, CRC right, the 13-byte signature block random
        block = draw(st.binary(min_size=13, max_size=13))
        data = bytearray(
            frame(msgid, payload, seq=seq, sysid=sysid, compid=compid, link_id=block[0],
                  timestamp=int.from_bytes(block[1:7], "little"), signature=block[7:])
        )  # fmt: skip
    return Broken(bytes(data), fault, good)


@st.composite
def unknown_id_frames(draw: st.DrawFn) -> bytes:
    """A well-formed frame (MAVLink 1 or 2) with a message id outside the dialect."""
    v1 = draw(st.booleans())
    if v1:
        msgid = draw(st.integers(0, 255).filter(lambda i: i not in KNOWN_IDS))
    else:
        msgid = draw(st.integers(256, 2**24 - 1).filter(lambda i: i not in KNOWN_IDS))
    return frame(msgid, draw(st.binary(max_size=255)), v1=v1, extra=draw(st.integers(0, 255)))


@st.composite
def valid_random(draw: st.DrawFn, ids: list[int], sysid: int, compid: int) -> bytes:
    """A frame that passes every check, of one of ``ids``, with random field values (NaN, inf, huge)."""
    msgid = draw(st.sampled_from(ids))
    v1 = msgid < 256 and draw(st.booleans())
    size = mavlink.mavlink_map[msgid].unpacker.size
    raw = draw(st.binary(min_size=0 if not v1 else size, max_size=size))
    # MAVLink 2 drops trailing zeros and the receiver pads them back: a short payload is legal.
    return frame(msgid, raw if not v1 else payload_of(msgid, raw), v1=v1, seq=draw(st.integers(0, 255)),
                 sysid=sysid, compid=compid)  # fmt: skip
