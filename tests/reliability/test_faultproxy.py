"""The fault proxy over real UDP on 127.0.0.1: every fault it applies is counted, and what arrives on
the far side agrees with the counts exactly (loopback loses nothing by itself); rates are within
statistical bounds of their settings; delays are never shorter than drawn and are bounded
generously above."""

from __future__ import annotations

import collections
import json
import math
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from tools.faultproxy import (
    TO_GS,
    TO_VEHICLE,
    Decision,
    FaultPlan,
    FaultProxy,
    Faults,
    Partition,
    parse_partition,
    split_packets,
)

from .rig import Rig

pytestmark = pytest.mark.timeout(60)
ROOT = Path(__file__).resolve().parents[2]


def _bound(p: float, n: int, sigmas: float = 4.5) -> float:
    return sigmas * math.sqrt(p * (1 - p) / n)


def _inversions(seq: list[int]) -> int:
    """Arrivals behind one that was sent later."""
    out, top = 0, -1
    for k in seq:
        if k < top:
            out += 1
        top = max(top, k)
    return out


# ---- framing --------------------------------------------------------------------------------


def test_datagrams_are_framed_into_packets_with_their_system_and_target():
    mav = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    hb = bytes(mav.heartbeat_encode(2, 12, 0, 0, 3, 3).pack(mav))
    cmd = bytes(mav.command_long_encode(42, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav))
    # All-zero SET_POSITION_TARGET fields: MAVLink 2 truncates the trailing zero bytes, target
    # included; the target is then 0 (broadcast).
    sp = bytes(mav.set_position_target_local_ned_encode(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav))
    v1 = mavlink.MAVLink(None, srcSystem=9, srcComponent=1)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    old = bytes(v1.command_long_encode(5, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(v1, force_mavlink1=True))
    signed_mav = mavlink.MAVLink(None, srcSystem=8, srcComponent=1)
    signed_mav.signing.secret_key = bytes(32)
    signed_mav.signing.sign_outgoing = True
    signed = bytes(signed_mav.command_long_encode(3, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(signed_mav))
    data = b"\x00junk" + hb + cmd + sp + old + signed + cmd[:5]
    packets = split_packets(data)
    assert [(p.sysid, p.msg_id, p.target) for p in packets] == [
        (None, -1, None),
        (7, 0, None),
        (7, 76, 42),
        (7, 84, 0),
        (9, 76, 5),
        (8, 76, 3),
        (None, -1, None),
    ]
    assert b"".join(data[p.start : p.end] for p in packets) == data
    assert packets[5].end - packets[5].start == len(signed) and len(signed) == len(cmd) + 13


# ---- the seeded decisions -------------------------------------------------------------------


def test_same_seed_same_decisions_whatever_the_other_streams_do():
    faults = {(None, None): Faults(loss=0.3, delay_s=0.05, jitter_s=0.02, duplicate=0.1, reorder=0.1, corrupt=0.05)}
    a, b, c = FaultPlan(5, faults), FaultPlan(5, faults), FaultPlan(6, faults)
    seq_a = [a.decide(TO_GS, 1) for _ in range(500)]
    seq_b: list[Decision] = []
    for _ in range(500):  # another vehicle's and the other direction's traffic interleaved
        b.decide(TO_GS, 2)
        b.decide(TO_VEHICLE, 1)
        seq_b.append(b.decide(TO_GS, 1))
    assert seq_a == seq_b
    seq_c = [c.decide(TO_GS, 1) for _ in range(500)]
    assert sum(x != y for x, y in zip(seq_a, seq_c, strict=True)) > 450
    drops = sum(d.drop for d in seq_a)
    assert abs(drops / 500 - 0.3) < _bound(0.3, 500)
    delays = np.array([d.delay_s for d in seq_a])
    assert delays.min() >= 0.03 - 1e-12 and delays.max() <= 0.07 + 1e-12


def test_the_same_seed_gives_the_same_run_over_udp():
    faults = {(None, None): Faults(loss=0.3, duplicate=0.1, corrupt=0.05)}
    runs = []
    for seed in (11, 11, 12):
        with Rig(FaultPlan(seed, faults), sysids=(1, 2)) as rig:
            for s in (1, 2):
                rig.send_from(s, 400, gap_s=0.0002)
            rig.settle(TO_GS, {1: 400, 2: 400})
            runs.append((
                {s: sorted(rig.indices(s)) for s in (1, 2)},
                sorted(rig.bad),
                rig.proxy.stats()["streams"],
            ))  # fmt: skip
    assert runs[0] == runs[1]
    assert runs[0][0] != runs[2][0]


# ---- each fault -----------------------------------------------------------------------------


def test_loss_per_direction_and_vehicle_within_the_statistical_bound():
    n = 1500
    plan = FaultPlan(1, {(TO_GS, None): Faults(loss=0.3), (TO_GS, 2): Faults(loss=0.6)})
    with Rig(plan, sysids=(1, 2)) as rig:
        for s in (1, 2):
            rig.send_from(s, n, gap_s=0.0002)
        rig.settle(TO_GS, {1: n, 2: n}, lambda s: len(rig.indices(s)))
        for s, p in ((1, 0.3), (2, 0.6)):
            c = rig.proxy.counters(TO_GS, s)
            got = rig.indices(s)
            assert c.datagrams == n and c.lost + c.sent == n
            assert len(got) == c.sent and len(set(got)) == len(got)  # exactly what the proxy let through
            assert abs(c.lost / n - p) < _bound(p, n), (s, c.lost / n)
        # The other direction is clean: 200 commands to each vehicle all arrive.
        addrs = {s: rig.gs_address_of(s) for s in (1, 2)}
        for k in range(200):
            for s in (1, 2):
                rig.gs_send(addrs[s], rig.gs_mav.command_long_encode(s, 1, 400, 0, k, 0, 0, 0, 0, 0, 0))
        rig.settle(TO_VEHICLE, {1: 200, 2: 200}, lambda s: len(rig.to_vehicle[s]))
        for s in (1, 2):
            assert sorted(int(a.msg.param1) for a in rig.to_vehicle[s]) == list(range(200))
            assert rig.proxy.counters(TO_VEHICLE, s).lost == 0


def test_delay_and_jitter_as_drawn():
    plan = FaultPlan(2, {(TO_GS, 1): Faults(delay_s=0.1), (TO_GS, 2): Faults(delay_s=0.06, jitter_s=0.04)})
    n = 200
    with Rig(plan, sysids=(1, 2), record=True) as rig:
        for s in (1, 2):
            rig.send_from(s, n, gap_s=0.002)
        rig.settle(TO_GS, {1: n, 2: n}, lambda s: len(rig.indices(s)))
        for s in (1, 2):
            drawn = np.array([d.delay_s for d in rig.proxy.decisions[(TO_GS, s)]])
            late = {a.msg.time_boot_ms: a.t - rig.sent_at[(s, a.msg.time_boot_ms)] for a in rig.arrivals(s)}
            latency = np.array([late[k] for k in range(n)])
            extra = latency - drawn
            # Never early (the rig stamps a datagram once its sendto returned, which on a busy
            # machine can be after the proxy got it: 5 ms of slack); late by scheduling only.
            assert extra.min() >= -0.005, extra.min()
            assert np.median(extra) < 0.05 and extra.max() < 1.0, (np.median(extra), extra.max())
            assert rig.proxy.counters(TO_GS, s).delayed == n
        lat1 = np.array([rig.arrivals(1)[k].t - rig.sent_at[(1, rig.indices(1)[k])] for k in range(n)])
        assert lat1.min() >= 0.095 and np.median(lat1) < 0.15
        drawn2 = np.array([d.delay_s for d in rig.proxy.decisions[(TO_GS, 2)]])
        assert drawn2.min() >= 0.02 and drawn2.max() <= 0.1 and drawn2.std() > 0.015  # +-40 ms uniform: 23 ms
        assert _inversions(rig.indices(2)) > 10  # jitter beyond the 2 ms spacing reorders
        assert _inversions(rig.indices(1)) == 0  # a fixed delay keeps the order


def test_duplicates_counted_exactly():
    n = 1000
    with Rig(FaultPlan(3, {(None, None): Faults(duplicate=0.2)}), sysids=(1,)) as rig:
        rig.send_from(1, n, gap_s=0.0003)
        rig.settle(TO_GS, {1: n}, lambda s: len(rig.indices(s)))
        c = rig.proxy.counters(TO_GS, 1)
        copies = collections.Counter(rig.indices(1))
        assert sorted(copies) == list(range(n))
        assert sum(1 for v in copies.values() if v == 2) == c.duplicated and max(copies.values()) == 2
        assert c.sent == n + c.duplicated
        assert abs(c.duplicated / n - 0.2) < _bound(0.2, n)


def test_reordering_counted_exactly():
    n = 1000
    with Rig(FaultPlan(4, {(None, None): Faults(reorder=0.1)}), sysids=(1,)) as rig:
        rig.send_from(1, n, gap_s=0.001)
        rig.settle(TO_GS, {1: n}, lambda s: len(rig.indices(s)))
        c = rig.proxy.counters(TO_GS, 1)
        got = rig.indices(1)
        assert sorted(got) == list(range(n))  # nothing lost, nothing twice
        assert _inversions(got) == c.reordered  # each reordered datagram overtaken once
        # A held datagram's successor is not held itself: p / (1 + p) of them, about 91.
        assert 45 <= c.reordered <= 140, c.reordered
        assert all(abs(a - b) <= 1 for a, b in zip(got, range(n), strict=True))  # swaps of neighbours


def test_corruption_is_caught_by_the_mavlink_crc_on_the_far_side():
    n = 1000
    with Rig(FaultPlan(5, {(None, None): Faults(corrupt=0.1)}), sysids=(1,)) as rig:
        rig.send_from(1, n, gap_s=0.0003)
        rig.settle(TO_GS, {1: n})
        c = rig.proxy.counters(TO_GS, 1)
        got = rig.indices(1)
        crc = [r for where, r in rig.bad if "invalid MAVLink CRC" in r]
        assert len(crc) == len(rig.bad) == c.corrupted  # one CRC failure per corrupted datagram
        assert len(got) == n - c.corrupted and len(set(range(n)) - set(got)) == c.corrupted
        assert abs(c.corrupted / n - 0.1) < _bound(0.1, n)


def test_a_partition_cuts_only_its_vehicle_in_both_directions():
    with Rig(FaultPlan(6), sysids=(1, 2, 3)) as rig:

        def phase(start: int) -> None:
            for s in (1, 2, 3):
                rig.send_from(s, 100, start=start, gap_s=0.0002)
            addrs = {s: rig.gs_address_of(s) for s in (1, 2, 3)}
            for s in (1, 2, 3):
                for k in range(start, start + 50):
                    rig.gs_send(addrs[s], rig.gs_mav.command_long_encode(s, 1, 400, 0, k, 0, 0, 0, 0, 0, 0))
                rig.gs_send(addrs[s], rig.gs_mav.heartbeat_encode(6, 8, 0, 0, 4, 3))  # no target: the session's
            rig.settle(TO_GS, {s: start + 100 for s in (1, 2, 3)}, lambda s: len(rig.indices(s)))
            rig.settle(TO_VEHICLE, {s: 51 * (start // 100 + 1) for s in (1, 2, 3)}, lambda s: len(rig.to_vehicle[s]))

        phase(0)
        rig.proxy.partition(2, 3600.0)
        phase(100)
        rig.proxy.heal(2)
        phase(200)
        for s in (1, 3):
            assert sorted(rig.indices(s)) == list(range(300))
            assert len(rig.to_vehicle[s]) == 153
            assert rig.proxy.counters(None, s).partitioned == 0
        assert sorted(rig.indices(2)) == [*range(100), *range(200, 300)]
        cmds = sorted(int(a.msg.param1) for a in rig.to_vehicle[2] if a.msg.get_type() == "COMMAND_LONG")
        assert cmds == [*range(50), *range(200, 250)]
        assert sum(a.msg.get_type() == "HEARTBEAT" for a in rig.to_vehicle[2]) == 2
        assert rig.proxy.counters(TO_GS, 2).partitioned == 100
        assert rig.proxy.counters(TO_VEHICLE, 2).partitioned == 51


def test_a_datagram_of_several_vehicles_is_split_and_decided_per_vehicle():
    """A router batching three vehicles into one datagram; vehicle 2 is cut off. Towards the
    vehicles, a command for 2 shares a datagram with a heartbeat for the session's vehicle."""
    plan = FaultPlan(7, partitions=[Partition(0.0, 3600.0, sysid=2)])
    with Rig(plan, sysids=(1, 2, 3)) as rig:
        for k in range(20):
            rig.send_raw_from(1, b"".join(rig.vehicle_packet(s, k) for s in (1, 2, 3)))
        rig.settle(TO_GS, {1: 20, 3: 20}, lambda s: len(rig.indices(s)))
        assert sorted(rig.indices(1)) == sorted(rig.indices(3)) == list(range(20))
        assert rig.indices(2) == []
        assert {a.addr for a in rig.arrivals()} == {rig.gs_address_of(1)}  # one session: the router's
        for s in (1, 2, 3):
            c = rig.proxy.counters(TO_GS, s)
            assert (c.datagrams, c.packets) == (20, 20)
            assert c.partitioned == (20 if s == 2 else 0)
        hb = rig.gs_mav.heartbeat_encode(6, 8, 0, 0, 4, 3)
        cmd = rig.gs_mav.command_long_encode(2, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        both = bytes(cmd.pack(rig.gs_mav)) + bytes(hb.pack(rig.gs_mav))
        rig.gs.sendto(both, rig.gs_address_of(1))
        rig.settle(TO_VEHICLE, {3: 1}, lambda s: len(rig.to_vehicle[1]))
        assert [a.msg.get_type() for a in rig.to_vehicle[1]] == ["HEARTBEAT"]
        assert rig.proxy.counters(TO_VEHICLE, 2).partitioned == 1
        assert rig.proxy.counters(TO_VEHICLE, 3).sent == 1  # the router's vehicle is the last it heard: 3


def test_a_scheduled_partition_starts_and_ends_on_time():
    """Vehicle 1 cut from 0.4 s to 0.9 s: what was sent well inside is gone, well outside is there."""
    plan = FaultPlan(8, partitions=[parse_partition("1@0.4+0.5/to_gs")])
    with Rig(plan, sysids=(1, 2)) as rig:
        t0 = rig.proxy.t0
        for k in range(130):
            for s in (1, 2):
                rig.send_from(s, 1, start=k, gap_s=0)
            time.sleep(0.01)
        rig.settle(TO_GS, {1: 130, 2: 130}, lambda s: len(rig.indices(s)))
        got = set(rig.indices(1))
        sent = {k: rig.sent_at[(1, k)] - t0 for k in range(130)}
        inside = {k for k, t in sent.items() if 0.45 < t < 0.85}
        outside = {k for k, t in sent.items() if t < 0.35 or t > 0.95}
        assert inside and outside
        assert not inside & got and outside <= got
        assert rig.proxy.counters(TO_GS, 1).partitioned == 130 - len(got)
        assert sorted(rig.indices(2)) == list(range(130))


# ---- life cycle and command line -------------------------------------------------------------


def test_stops_cleanly_and_by_itself_after_its_run_time():
    gs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gs.bind(("127.0.0.1", 0))
    proxy = FaultProxy(("127.0.0.1", 0), gs.getsockname(), max_runtime_s=0.3).start()
    assert proxy.running
    deadline = time.monotonic() + 5.0
    while proxy.running and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not proxy.running and proxy.error is None
    proxy.stop()
    assert proxy._sock.fileno() == -1  # closed
    other = FaultProxy(("127.0.0.1", 0), gs.getsockname()).start()
    other.stop()
    assert not other.running
    gs.close()


def test_the_command_line_proxies_and_reports_its_counts(tmp_path: Path):
    gs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gs.bind(("127.0.0.1", 0))
    gs.setblocking(False)
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    listen = probe.getsockname()[1]
    probe.close()
    stats = tmp_path / "stats.json"
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "tools" / "faultproxy.py"), "--listen", f"127.0.0.1:{listen}",
         "--forward", f"127.0.0.1:{gs.getsockname()[1]}", "--loss", "0.5", "--vehicle", "2:loss=0",
         "--seed", "3", "--duration", "4", "--stats", str(stats)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env={"PYTHONPATH": str(ROOT)},
    )  # fmt: skip
    try:
        vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        mavs = {s: mavlink.MAVLink(None, srcSystem=s, srcComponent=1) for s in (1, 2)}
        received: collections.Counter[int] = collections.Counter()
        parser = mavlink.MAVLink(None)

        def drain() -> None:
            while True:
                try:
                    data = gs.recv(65535)
                except BlockingIOError:
                    return
                for msg in parser.parse_buffer(data) or []:
                    received[msg.get_srcSystem()] += 1

        t0 = time.monotonic()
        while time.monotonic() - t0 < 3.0:  # until the proxy is up, datagrams go nowhere
            for s in (1, 2):
                vehicle.sendto(bytes(mavs[s].heartbeat_encode(2, 12, 0, 0, 3, 3).pack(mavs[s])), ("127.0.0.1", listen))
            drain()
            time.sleep(0.005)
        time.sleep(0.2)
        drain()
        out, err = proc.communicate(timeout=10)
    finally:
        proc.kill()
        gs.close()
    assert proc.returncode == 0, err
    report = json.loads(stats.read_text())
    s1, s2 = report["streams"]["to_gs/1"], report["streams"]["to_gs/2"]
    assert received[1] == s1["sent"] == s1["datagrams"] - s1["lost"]
    assert received[2] == s2["sent"] == s2["datagrams"] and s2["lost"] == 0
    assert s1["datagrams"] >= 100 and abs(s1["lost"] / s1["datagrams"] - 0.5) < _bound(0.5, s1["datagrams"])
    assert json.loads(out)["to_gs"]["lost"] == s1["lost"]


@pytest.mark.parametrize("args, message", [
    (["--loss", "1.5"], "loss must be a probability"),
    (["--partition", "3@x+5"], "expected SYSID|all@START+DURATION"),
    (["--vehicle", "300:loss=1"], "expected SYSID[/DIRECTION]"),
    (["--to-gs", "lost=0.1"], "expected NAME=VALUE"),
    (["--listen", "nowhere"], "expected HOST:PORT"),
])  # fmt: skip
def test_bad_command_lines_get_one_line_and_exit_2(args: list[str], message: str):
    base = ["--listen", "127.0.0.1:0", "--forward", "127.0.0.1:9", "--duration", "0"]
    cmd = [sys.executable, str(ROOT / "tools" / "faultproxy.py"), *base, *args]
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env={"PYTHONPATH": str(ROOT)}, timeout=30)
    assert out.returncode == 2
    assert message in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr
