"""The MAVLink dialect gs speaks: ardupilotmega (a superset of common), MAVLink 2."""

from __future__ import annotations

import hashlib
import hmac
import struct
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


_V2_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")


def _plain_types() -> dict[int, tuple[Any, bytes, int, tuple[int, ...]]]:
    """Message types with scalar numeric fields only (no arrays, no strings), by id:
    (class, CRC extra byte, payload size, wire-to-field order)."""
    out = {}
    for msg_id, cls in mavlink.mavlink_map.items():
        fmt = cls.unpacker.format.lstrip("<")
        if sum(cls.lengths) != len(cls.lengths) or not all(c in "bBhHiIqQfd" for c in fmt):
            continue
        out[msg_id] = (cls, bytes([cls.crc_extra]), cls.unpacker.size, tuple(cls.orders))
    return out


_PLAIN = _plain_types()


def fast_parse(parser: Parser, data: bytes) -> list[mavlink.MAVLink_message] | None:
    """The messages of a datagram made only of whole, unsigned MAVLink 2 frames of plain types
    (scalar fields; telemetry such as LOCAL_POSITION_NED, ATTITUDE, HEARTBEAT) with good CRCs,
    decoded exactly as ``parser.parse_buffer`` would; None for anything else (a signed or bad
    frame, a MAVLink 1 one, strings or arrays, a stub), which then takes pymavlink's path.

    pymavlink feeds a datagram through its byte-wise parser state machine; for the thousands of
    telemetry datagrams a second of a big fleet brings, that machinery was three quarters of
    the receive cost. Only for a parser without a signing key and with an empty buffer."""
    if parser.signing.secret_key is not None or parser.buf_len() != 0:
        return None
    out: list[mavlink.MAVLink_message] = []
    off, size = 0, len(data)
    while off < size:
        if size - off < 12 or data[off] != 0xFD or data[off + 2] != 0:
            return None
        mlen = data[off + 1]
        end = off + 12 + mlen
        if end > size:
            return None
        _, _, _, compat, seq, src_sys, src_comp, id_low, id_high = _V2_HEADER.unpack_from(data, off)
        msg_id = id_low | (id_high << 16)
        kind = _PLAIN.get(msg_id)
        if kind is None:
            return None
        cls, crc_extra, csize, order = kind
        crc = _CRC.unpack_from(data, end - 2)[0]
        if mavlink.x25crc(data[off + 1 : end - 2] + crc_extra).crc != crc:
            return None
        payload = data[off + 10 : end - 2]
        if len(payload) < csize:
            payload = payload + bytes(csize - len(payload))
        t = cls.unpacker.unpack(payload[:csize])
        m = cls(*[t[k] for k in order])
        msgbuf = bytearray(data[off:end])
        m._signed = False
        m._msgbuf = msgbuf
        m._payload = msgbuf[6:-2]
        m._crc = crc
        m._header = mavlink.MAVLink_header(msg_id, 0, compat, mlen, seq, src_sys, src_comp)
        out.append(m)
        off = end
    parser.total_bytes_received += size
    parser.total_packets_received += len(out)
    return out


_SPT = mavlink.MAVLink_set_position_target_local_ned_message
_SPT_ID = _SPT.id
_SPT_CRC_EXTRA = bytes([_SPT.crc_extra])


def pack_set_position_target_local_ned(mav: Parser, time_boot_ms: int, target_system: int, target_component: int,
                                       coordinate_frame: int, type_mask: int, pos: tuple[float, ...],
                                       vel: tuple[float, ...], yaw: float) -> bytes:  # fmt: skip
    """The bytes of ``mav.set_position_target_local_ned_encode(...)`` with zero acceleration and
    yaw rate, ``.pack(mav)``: the same payload struct, trailing zeros cut, header and CRC, without
    building a message object (a control loop sends one per vehicle and tick). A signing
    encoder takes pymavlink's path. Like ``pack``, it stamps ``mav.seq`` and does not advance it."""
    if mav.signing.sign_outgoing:
        msg = mav.set_position_target_local_ned_encode(time_boot_ms, target_system, target_component,
                                                       coordinate_frame, type_mask, *pos, *vel, 0.0, 0.0, 0.0,
                                                       yaw, 0.0)  # fmt: skip
        return bytes(msg.pack(mav))
    payload = _SPT.unpacker.pack(time_boot_ms, *pos, *vel, 0.0, 0.0, 0.0, yaw, 0.0, type_mask, target_system,
                                 target_component, coordinate_frame)  # fmt: skip
    payload = payload.rstrip(b"\x00") or payload[:1]  # MAVLink 2 cuts trailing zeros, keeping one byte
    body = _V2_HEADER.pack(0xFD, len(payload), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent, _SPT_ID & 0xFFFF,
                           _SPT_ID >> 16) + payload  # fmt: skip
    return body + _CRC.pack(mavlink.x25crc(body[1:] + _SPT_CRC_EXTRA).crc)
