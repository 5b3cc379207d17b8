"""The fast datagram parser decodes exactly what pymavlink's parser decodes, or steps aside."""

from __future__ import annotations

import math
import random

import pytest

from groundstation.link.mav import MAVLink, fast_parse, mavlink, new_mav, signing_key

PLAIN = ["LOCAL_POSITION_NED", "ATTITUDE", "GLOBAL_POSITION_INT", "HEARTBEAT", "SYS_STATUS", "EXTENDED_SYS_STATE",
         "GPS_GLOBAL_ORIGIN", "COMMAND_ACK", "TIMESYNC", "VFR_HUD", "SET_POSITION_TARGET_LOCAL_NED"]  # fmt: skip


def _random_message(mav: MAVLink, name: str, rng: random.Random) -> mavlink.MAVLink_message:
    cls = next(c for c in mavlink.mavlink_map.values() if c.msgname == name)
    values = []
    for ftype in cls.fieldtypes:
        if ftype == "float":
            values.append(rng.choice([0.0, 1.5, -2.25, math.nan, rng.uniform(-1e3, 1e3)]))
        elif ftype == "double":
            values.append(rng.uniform(-1e6, 1e6))
        else:
            bits = int("".join(ch for ch in ftype if ch.isdigit()) or 8)
            lo, hi = (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1) if not ftype.startswith("u") else (0, 2**bits - 1)
            values.append(rng.choice([0, lo, hi, rng.randint(lo, hi)]) if ftype != "char" else 0)
    return cls(*values)


def _pack(mav: MAVLink, msg: mavlink.MAVLink_message) -> bytes:
    buf = bytes(msg.pack(mav))
    mav.seq = (mav.seq + 1) % 256
    return buf


def _same(a: mavlink.MAVLink_message, b: mavlink.MAVLink_message) -> None:
    assert type(a) is type(b)
    for name in a.get_fieldnames():
        x, y = getattr(a, name), getattr(b, name)
        assert x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y)), name
    assert bytes(a.get_msgbuf()) == bytes(b.get_msgbuf())
    assert bytes(a.get_payload()) == bytes(b.get_payload())
    assert a.get_crc() == b.get_crc() and a._signed == b._signed
    ha, hb = a.get_header(), b.get_header()
    assert vars(ha) == vars(hb)
    assert a.get_srcSystem() == b.get_srcSystem() and a.get_seq() == b.get_seq()


def test_decodes_what_pymavlink_decodes() -> None:
    rng = random.Random(8)
    mav = MAVLink(None, srcSystem=42, srcComponent=1)
    for _ in range(300):
        msgs = [_random_message(mav, rng.choice(PLAIN), rng) for _ in range(rng.randint(1, 4))]
        data = b"".join(_pack(mav, m) for m in msgs)
        fast_parser, slow_parser = new_mav(255, 190, None), new_mav(255, 190, None)
        fast = fast_parse(fast_parser, data)
        slow = slow_parser.parse_buffer(data)
        assert fast is not None and slow is not None and len(fast) == len(slow) == len(msgs)
        for a, b in zip(fast, slow, strict=True):
            _same(a, b)
        assert fast_parser.total_packets_received == slow_parser.total_packets_received
        assert fast_parser.total_bytes_received == slow_parser.total_bytes_received


def test_steps_aside_for_anything_else() -> None:
    mav = MAVLink(None, srcSystem=42, srcComponent=1)
    good = _pack(mav, mav.local_position_ned_encode(1, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0))
    text = _pack(mav, mav.statustext_encode(4, b"hello"))  # a string field
    bad_crc = good[:-1] + bytes([good[-1] ^ 1])
    signer = new_mav(42, 1, signing_key("k"))
    signed = bytes(signer.local_position_ned_encode(1, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0).pack(signer))
    for data in (text, good + text, bad_crc, good[:-3], b"\x00" + good, signed, good + b"\xfd"):
        assert fast_parse(new_mav(255, 190, None), data) is None
    keyed = new_mav(255, 190, signing_key("k"))
    assert fast_parse(keyed, good) is None  # a station with a key checks signatures: pymavlink's path


@pytest.mark.parametrize("name", PLAIN)
def test_every_plain_type_is_taken(name: str) -> None:
    mav = MAVLink(None, srcSystem=3, srcComponent=1)
    data = _pack(mav, _random_message(mav, name, random.Random(1)))
    got = fast_parse(new_mav(255, 190, None), data)
    assert got is not None and got[0].get_type() == name
