"""The MAVLink dialect gs speaks: ardupilotmega (a superset of common), MAVLink 2."""

from __future__ import annotations

import hashlib
import time
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

MAVLink = mavlink.MAVLink
Message = mavlink.MAVLink_message

SIGNING_EPOCH_S = 1420070400  # 2015-01-01T00:00:00Z: MAVLink 2 signing timestamps count 10 us from here


def signing_key(passphrase: str) -> bytes:
    """32-byte signing key of a passphrase: SHA-256 of its ASCII bytes (MAVProxy's derivation)."""
    return hashlib.sha256(passphrase.encode("ascii")).digest()


def signing_timestamp() -> int:
    return int((time.time() - SIGNING_EPOCH_S) * 100_000)


def new_mav(sysid: int, compid: int, key: bytes | None, link_id: int = 0) -> Any:
    """An encoder/parser with this identity; signs outgoing and requires signed input with a key."""
    mav = MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.robust_parsing = True
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = link_id
        mav.signing.timestamp = signing_timestamp()
        mav.signing.allow_unsigned_callback = lambda _mav, _msg_id: False
    return mav
