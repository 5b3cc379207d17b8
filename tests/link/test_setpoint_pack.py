"""The packed setpoint is byte for byte what pymavlink encodes and packs."""

from __future__ import annotations

import math
import random

from groundstation.link.mav import MAVLink, new_mav, pack_set_position_target_local_ned, signing_key


def test_same_bytes_as_pymavlink() -> None:
    rng = random.Random(4)
    ours, theirs = MAVLink(None, srcSystem=255, srcComponent=190), MAVLink(None, srcSystem=255, srcComponent=190)
    values = [0.0, -0.0, 1.0, -3.5, math.nan, 1e-30, rng.uniform(-50, 50)]
    for k in range(500):
        ours.seq = theirs.seq = k % 256
        pos = tuple(rng.choice(values) for _ in range(3))
        vel = tuple(rng.choice(values) for _ in range(3))
        yaw = rng.choice(values)
        mask = rng.choice([0, 3527, 2552, 4088, 0xFFFF])
        args = (rng.choice([0, k, 2**32 - 1]), rng.randint(0, 255), rng.choice([0, 1]), rng.choice([0, 1, 8]), mask)
        got = pack_set_position_target_local_ned(ours, *args, pos, vel, yaw)
        want = bytes(
            theirs.set_position_target_local_ned_encode(*args, *pos, *vel, 0.0, 0.0, 0.0, yaw, 0.0).pack(theirs)
        )
        assert got == want, (args, pos, vel, yaw)
    assert ours.seq == theirs.seq  # neither advances the sequence


def test_all_zero_payload_keeps_one_byte() -> None:
    a, b = MAVLink(None, srcSystem=1, srcComponent=1), MAVLink(None, srcSystem=1, srcComponent=1)
    zero = (0.0, 0.0, 0.0)
    got = pack_set_position_target_local_ned(a, 0, 0, 0, 0, 0, zero, zero, 0.0)
    assert got == bytes(b.set_position_target_local_ned_encode(0, 0, 0, 0, 0, *zero, *zero, *zero, 0.0, 0.0).pack(b))
    assert got[1] == 1


def test_signed_encoder_signs() -> None:
    mav = new_mav(255, 190, signing_key("k"))
    packet = pack_set_position_target_local_ned(mav, 1, 1, 1, 1, 3527, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 0.0)
    assert packet[2] & 1 and len(packet) == 12 + packet[1] + 13
