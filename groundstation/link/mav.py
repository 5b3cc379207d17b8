"""The MAVLink dialect gs speaks: ardupilotmega (a superset of common), MAVLink 2."""

from __future__ import annotations

import hashlib
import hmac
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


NEW_STREAM_WINDOW = 6_000_000  # 60 s in signing ticks: how far behind a first-seen stream may be


def _refuse_unsigned(_mav: Any, _msg_id: int) -> bool:
    return False


class Parser(mavlink.MAVLink):
    """pymavlink's codec with the signature checked before its timestamp is believed.

    pymavlink stores a stream's timestamp before comparing the signature, so one forged packet
    with a far-future timestamp would make every later genuine packet of that stream look
    replayed. Here the hash comes first and only a good packet moves the stream's timestamp;
    replays (a timestamp not newer than the stream's last) are counted in ``replayed``.
    """

    def __init__(self, sysid: int, compid: int) -> None:
        super().__init__(None, srcSystem=sysid, srcComponent=compid)
        self.robust_parsing = True
        self.replayed = 0

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        key = self.signing.secret_key
        assert key is not None
        if not hmac.compare_digest(hashlib.sha256(key + bytes(msgbuf[:-6])).digest()[:6], bytes(msgbuf[-6:])):
            return False
        stamp = int.from_bytes(msgbuf[-12:-6], "little")
        stream = (msgbuf[-13], srcSystem, srcComponent)
        last = self.signing.stream_timestamps.get(stream)
        stale = stamp <= last if last is not None else stamp + NEW_STREAM_WINDOW < self.signing.timestamp
        if stale:
            self.replayed += 1
            return False
        self.signing.stream_timestamps[stream] = stamp
        self.signing.timestamp = max(self.signing.timestamp, stamp)
        return True

    def discard_partial(self) -> bool:
        """Drop a frame left incomplete at the end of a datagram; True if there was one.

        Over UDP a frame never continues in the next datagram: kept, the stub would swallow
        the start of the next (good) datagram.
        """
        if self.buf_len() == 0:
            return False
        self.buf = bytearray()
        self.buf_index = 0
        self.expected_length = mavlink.HEADER_LEN_V1 + 2
        return True


def new_signing(key: bytes | None, link_id: int = 0) -> Any:
    """Signing state: signs outgoing and refuses unsigned input when there is a key."""
    signing = mavlink.MAVLinkSigning()
    if key is not None:
        signing.secret_key = key
        signing.sign_outgoing = True
        signing.link_id = link_id
        signing.timestamp = signing_timestamp()
        signing.allow_unsigned_callback = _refuse_unsigned
    return signing


def new_mav(sysid: int, compid: int, key: bytes | None, link_id: int = 0, signing: Any = None) -> Parser:
    """An encoder/parser with this identity; signs outgoing and requires signed input with a key.

    Parsers given the same ``signing`` share replay protection (stream timestamps).
    """
    mav = Parser(sysid, compid)
    mav.signing = signing if signing is not None else new_signing(key, link_id)
    return mav
