"""Fleet configuration from the command line and from a fleet YAML file.

A fleet file::

    connections: [udpin:0.0.0.0:14550, tcp:192.168.1.20:5760]   # pymavlink connection strings
    networks: [[udpin:0.0.0.0:14551]]                           # further MAVLink networks (optional)
    gcs: {sysid: 255, compid: 190}                              # this station's identity
    swarm_origin: [47.397742, 8.545594, 488.0]                  # deg, deg, m AMSL (default: first home)
    stream_rate_hz: 50                                          # Hz
    lost_after_s: 2.5                                           # s without a heartbeat

``connections`` are network 0: links to the same vehicles, a system id naming one vehicle on
all of them. Each list in ``networks`` is one more MAVLink network (network 1, 2, ...) with
system ids of its own: past 254 vehicles a swarm needs more than one. A vehicle with system
id s on network n is vehicle ``n:s`` (see ``groundstation.link.ids``).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from groundstation.link.fleet import FleetConfig
from groundstation.link.frames import Geodetic
from groundstation.link.ids import MAX_NETWORKS
from groundstation.link.mav import signing_key


class ConfigError(Exception):
    """A bad fleet file or option; the message names the file or option and the key."""


def add_link_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--connect",
        action="append",
        metavar="URL",
        help="pymavlink connection string (repeatable; default udpin:0.0.0.0:14550)",
    )
    p.add_argument(
        "--network",
        action="append",
        metavar="URL",
        help="a connection to one more MAVLink network, with system ids of its own (repeatable: "
        "network 1, 2, ...; for more than 254 vehicles)",
    )
    p.add_argument("--fleet", type=Path, help="fleet YAML with connections, identity, origin")
    p.add_argument("--gcs-sysid", type=int, default=None, help="this station's system id (default 255)")
    p.add_argument("--gcs-compid", type=int, default=None, help="this station's component id (default 190)")
    p.add_argument("--signing-key", metavar="PASSPHRASE", help="MAVLink 2 signing passphrase")
    p.add_argument("--no-tlog", action="store_true", help="do not record the session tlog")
    p.add_argument("--sessions-dir", type=Path, help="where session tlogs go (default ~/.local/share/gs/sessions)")


def _number(where: str, raw: Any, lo: float, hi: float) -> float:
    if isinstance(raw, bool) or not isinstance(raw, int | float) or not math.isfinite(raw) or not lo <= raw <= hi:
        raise ConfigError(f"{where}: expected a number in [{lo:g}, {hi:g}], got {raw!r}")
    return float(raw)


def _load_fleet_file(path: Path) -> dict[str, Any]:
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read fleet file ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: fleet file is not UTF-8 text (byte {exc.start})") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping with 'connections'")
    allowed = {"connections", "networks", "gcs", "swarm_origin", "stream_rate_hz", "lost_after_s"}
    unknown = set(data) - allowed
    if unknown:
        raise ConfigError(f"{path}: unknown key '{sorted(unknown)[0]}'")
    out: dict[str, Any] = {}
    conns = data.get("connections")
    if conns is not None:
        if not isinstance(conns, list) or not conns or not all(isinstance(c, str) and c for c in conns):
            raise ConfigError(f"{path}: 'connections' must be a non-empty list of connection strings")
        out["connections"] = tuple(conns)
    nets = data.get("networks")
    if nets is not None:
        if not isinstance(nets, list) or not all(
            isinstance(n, list) and n and all(isinstance(c, str) and c for c in n) for n in nets
        ):
            raise ConfigError(f"{path}: 'networks' must be a list of non-empty lists of connection strings")
        if len(nets) >= MAX_NETWORKS:
            raise ConfigError(f"{path}: 'networks': at most {MAX_NETWORKS - 1} further networks, got {len(nets)}")
        out["networks"] = [tuple(n) for n in nets]
    gcs = data.get("gcs")
    if gcs is not None:
        if not isinstance(gcs, dict) or set(gcs) - {"sysid", "compid"}:
            raise ConfigError(f"{path}: 'gcs' must be a mapping with 'sysid' and/or 'compid'")
        if "sysid" in gcs:
            out["sysid"] = int(_number(f"{path}: 'gcs.sysid'", gcs["sysid"], 1, 255))
        if "compid" in gcs:
            out["compid"] = int(_number(f"{path}: 'gcs.compid'", gcs["compid"], 1, 255))
    origin = data.get("swarm_origin")
    if origin is not None:
        if not isinstance(origin, list) or len(origin) != 3:
            raise ConfigError(f"{path}: 'swarm_origin' must be [lat_deg, lon_deg, alt_m]")
        out["swarm_origin"] = Geodetic(
            _number(f"{path}: 'swarm_origin[0]'", origin[0], -90, 90),
            _number(f"{path}: 'swarm_origin[1]'", origin[1], -180, 180),
            _number(f"{path}: 'swarm_origin[2]'", origin[2], -1000, 10000),
        )
    if "stream_rate_hz" in data:
        out["stream_rate_hz"] = _number(f"{path}: 'stream_rate_hz'", data["stream_rate_hz"], 1, 200)
    if "lost_after_s" in data:
        out["lost_after_s"] = _number(f"{path}: 'lost_after_s'", data["lost_after_s"], 0.5, 60)
    return out


def on_networks(first: Sequence[str], extra: Sequence[Sequence[str]]) -> tuple[tuple[str, ...], tuple[int, ...]]:
    """FleetConfig ``connections`` and ``networks`` for network 0's connections ``first`` and
    one list of connections for each further network."""
    connections = (*first, *(url for net in extra for url in net))
    return connections, (0,) * len(first) + tuple(k for k, net in enumerate(extra, 1) for _ in net)


def fleet_config(args: argparse.Namespace) -> FleetConfig:
    values: dict[str, Any] = _load_fleet_file(args.fleet) if args.fleet else {}
    if args.connect:
        values["connections"] = tuple(args.connect)
    if getattr(args, "network", None):
        if len(args.network) >= MAX_NETWORKS:
            raise ConfigError(f"--network: at most {MAX_NETWORKS - 1} further networks, got {len(args.network)}")
        values["networks"] = [(url,) for url in args.network]
    extra = values.pop("networks", [])
    if extra:
        values["connections"], values["networks"] = on_networks(
            values.get("connections", FleetConfig.connections), extra
        )
    for name, key in (("gcs_sysid", "sysid"), ("gcs_compid", "compid")):
        value = getattr(args, name)
        if value is not None:
            if not 1 <= value <= 255:
                raise ConfigError(f"--{name.replace('_', '-')}: expected 1..255, got {value}")
            values[key] = value
    if args.signing_key is not None:
        if not args.signing_key or not args.signing_key.isascii():
            raise ConfigError("--signing-key: expected a non-empty ASCII passphrase")
        values["signing_key"] = signing_key(args.signing_key)
    values["tlog"] = not args.no_tlog
    if args.sessions_dir is not None:
        values["sessions_dir"] = args.sessions_dir
    return FleetConfig(**values)
