"""``gs status``: connect, discover the fleet, print what every vehicle reports."""

from __future__ import annotations

import asyncio
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

from groundstation.cliutil import OneLineParser
from groundstation.link.ids import label

if TYPE_CHECKING:
    from groundstation.link.fleet import FleetConfig
    from groundstation.link.telemetry import VehicleSnapshot


def _fmt(v: float | None, spec: str = ".1f") -> str:
    return "-" if v is None else format(v, spec)


def table(snapshots: list[VehicleSnapshot]) -> str:
    from groundstation.bench.stats import table as render

    rows = []
    for s in snapshots:
        pos = "-" if s.pos_enu_m is None else "{:.1f},{:.1f},{:.1f}".format(*s.pos_enu_m)
        rows.append([
            label(s.sysid), s.autopilot, s.mode, "yes" if s.armed else "no", s.landed_state, pos,
            _fmt(s.battery_voltage_v), _fmt(None if s.battery_remaining is None else 100 * s.battery_remaining, ".0f"),
            "LOST" if s.lost else _fmt(s.heartbeat_age_s), _fmt(100 * s.packet_loss), _fmt(
                None if s.rtt_s is None else 1000 * s.rtt_s), _fmt(s.rx_rate_hz, ".0f"), s.link,
        ])  # fmt: skip
    return render(["sysid", "autopilot", "mode", "armed", "landed", "ENU m", "V", "batt %", "hb age s",
                   "loss %", "rtt ms", "rx Hz", "link"], rows)  # fmt: skip


async def _run(config: FleetConfig, seconds: float) -> int:
    from groundstation.link.fleet import Fleet

    async with Fleet(config) as fleet:
        await asyncio.sleep(seconds)
        snaps = fleet.snapshots()
        if not snaps:
            sys.stderr.write(f"gs status: no vehicles heard on {', '.join(config.connections)} in {seconds:g} s\n")
            return 1
        sys.stdout.write(table(snaps) + "\n")
        for alert in fleet.alerts:
            sys.stdout.write(f"alert: vehicle {label(alert.sysid)}: {alert.text}\n")
        c = fleet.link_counters()
        sys.stdout.write(
            f"link: {c['rx_messages']} messages in, {c['rx_dropped']} refused ({c['rx_bad']} bad frames, "
            f"{c['rx_unknown']} unknown ids, {c['rx_bad_signature']} bad signatures of which {c['rx_replayed']} "
            f"replayed, {c['rx_unsigned']} unsigned)\n"
        )
        if fleet.tlog is not None:
            sys.stdout.write(f"tlog: {fleet.tlog.path}\n")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    from groundstation.link.config import ConfigError, add_link_arguments, fleet_config

    p = OneLineParser(prog="gs status", description="Discover vehicles and print their state.")
    add_link_arguments(p)
    p.add_argument("--seconds", type=float, default=3.0, help="how long to listen (default 3)")
    args = p.parse_args(argv)
    if not 0.5 <= args.seconds <= 3600:
        p.error(f"argument --seconds: expected 0.5..3600, got {args.seconds}")
    try:
        config = fleet_config(args)
        return asyncio.run(_run(config, args.seconds))
    except ConfigError as exc:
        p.error(str(exc))
    except Exception as exc:
        from groundstation.link.transport import LinkError

        if isinstance(exc, LinkError | FileExistsError | PermissionError):
            sys.stderr.write(f"gs status: error: {exc}\n")
            return 2
        raise
