"""``gs sitl`` / ``python -m sitl``: run the bundled multi-vehicle simulator.

Arguments are checked before anything heavy is imported; a bad value is reported on one line
with exit status 2.
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

EXIT_USAGE = 2


class OneLineParser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(EXIT_USAGE)


def _positive_int(limit: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if not 1 <= value <= limit:
            raise argparse.ArgumentTypeError(f"expected 1..{limit}, got {value}")
        return value

    return parse


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text}")
    return value


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a UDP port number, got {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"expected a port in 0..65535, got {value}")
    return value


def _triple(name: str) -> Callable[[str], tuple[float, float, float]]:
    def parse(text: str) -> tuple[float, float, float]:
        parts = text.split(",")
        try:
            values = [float(p) for p in parts]
        except ValueError:
            values = []
        if len(values) != 3 or any(v != v for v in values):
            raise argparse.ArgumentTypeError(f"expected {name} as three comma-separated numbers, got {text!r}")
        return (values[0], values[1], values[2])

    return parse


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        number = float(value)
    except ValueError:
        number = float("nan")
    if not sep or not name or number != number:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return name.strip().upper(), number


def signing_key(passphrase: str) -> bytes:
    """The 32-byte MAVLink 2 signing key of a passphrase: SHA-256 of it, as MAVProxy derives it."""
    import hashlib

    return hashlib.sha256(passphrase.encode("ascii")).digest()


def build_parser(prog: str = "gs sitl") -> argparse.ArgumentParser:
    p = OneLineParser(
        prog=prog,
        description="Bundled multi-vehicle quadrotor SITL speaking MAVLink 2 like PX4 and ArduPilot.",
        epilog=(
            "Ports (as PX4 multi-vehicle SITL): vehicle i (sysid i+1) sends to the GCS port from local "
            "port GCS_LOCAL_BASE+i and to API port API_BASE+i from local port API_LOCAL_BASE+i. "
            "One MAVLink network holds 254 vehicles: with more, the vehicles are split into networks "
            "of NETWORK_SIZE, network n sending to GCS port + n with system ids from SYSID_START again."
        ),
    )
    p.add_argument("--drones", type=_positive_int(1024), default=1, help="number of vehicles (default 1)")
    p.add_argument(
        "--autopilot", default="px4", help="px4, ardupilot, or a comma list cycled over the vehicles (default px4)"
    )
    timing = p.add_mutually_exclusive_group()
    timing.add_argument("--speed", type=_positive_float, default=1.0, help="simulation speed factor (default 1)")
    timing.add_argument("--lockstep", action="store_true", help="run as fast as possible")
    p.add_argument("--duration", type=_positive_float, help="stop after this many simulated seconds")
    p.add_argument("--gcs-host", default="127.0.0.1", help="address the vehicles send to (default 127.0.0.1)")
    p.add_argument("--gcs-port", type=_port, default=14550, help="GCS port every vehicle sends to (default 14550)")
    p.add_argument(
        "--api-base-port", type=_port, default=14540, help="vehicle i also sends to this port + i (default 14540)"
    )
    p.add_argument(
        "--gcs-local-base",
        type=_port,
        default=18570,
        help="vehicle i binds its GCS link to this port + i; 0 picks free ports (default 18570)",
    )
    p.add_argument(
        "--api-local-base",
        type=_port,
        default=14580,
        help="vehicle i binds its API link to this port + i; 0 picks free ports (default 14580)",
    )
    p.add_argument("--spacing", type=_positive_float, default=3.0, help="spawn grid spacing in m (default 3)")
    p.add_argument("--origin", type=_triple("LAT,LON,ALT"), help="geodetic origin (default PX4 SITL home)")
    p.add_argument("--world", type=Path, help="world YAML with obstacles and gates")
    p.add_argument("--airframe", type=Path, help="airframe YAML (default: bundled quad_x_1kg)")
    p.add_argument("--wind", type=_triple("N,E,D m/s"), default=(0.0, 0.0, 0.0), help="mean wind N,E,D in m/s")
    p.add_argument("--gusts", type=float, default=0.0, help="gust standard deviation in m/s (default 0)")
    p.add_argument("--seed", type=int, default=0, help="random seed for the gusts (default 0)")
    p.add_argument(
        "--param",
        type=_param,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set an autopilot parameter on every vehicle that has it (repeatable)",
    )
    p.add_argument(
        "--sysid-start",
        type=_positive_int(254),
        default=1,
        help="system id of the first vehicle (default 1), like PX4's instance numbering",
    )
    p.add_argument(
        "--network-size",
        type=_positive_int(254),
        help="vehicles per GCS network, each with its own GCS port and system ids "
        "(default: up to 254 in one; more are split evenly)",
    )
    p.add_argument(
        "--signing-key",
        metavar="PASSPHRASE",
        help="MAVLink 2 signing: sign all messages, accept only messages signed with this key",
    )
    p.add_argument(
        "--no-api-streams",
        action="store_true",
        help="API links send no telemetry until asked (when no offboard API listens: saves the simulator's CPU)",
    )
    p.add_argument("--summary", type=Path, help="write a JSON ground-truth summary here on exit")
    p.add_argument("--force", action="store_true", help="overwrite an existing --summary file")
    p.add_argument("--quiet", action="store_true", help="no status line")
    return p


def main(argv: Sequence[str] | None = None, prog: str = "gs sitl") -> int:
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    if args.gusts < 0:
        parser.error(f"argument --gusts: expected a non-negative number, got {args.gusts}")
    if args.summary is not None and args.summary.exists() and not args.force:
        parser.error(f"argument --summary: {args.summary} exists (use --force to overwrite)")
    if args.signing_key is not None and (not args.signing_key or not args.signing_key.isascii()):
        parser.error("argument --signing-key: expected a non-empty ASCII passphrase")
    for port_arg in ("gcs_port", "api_base_port"):
        if getattr(args, port_arg) == 0:
            parser.error(f"argument --{port_arg.replace('_', '-')}: expected a port in 1..65535")
    if args.api_base_port + args.drones - 1 > 65535:
        parser.error("argument --api-base-port: the API ports of all drones must fit below 65536")
    from sitl.networks import balanced_network_size, network_count

    if args.network_size is None:
        args.network_size = balanced_network_size(args.drones)
    networks = network_count(args.drones, args.network_size)
    if args.gcs_port + networks - 1 > 65535:
        parser.error(f"argument --gcs-port: the GCS ports of all {networks} networks must fit below 65536")

    from sitl import geo
    from sitl.airframe import load_airframe
    from sitl.endpoint import Fleet, Ports
    from sitl.errors import SitlError
    from sitl.runner import Runner, summary, write_json_atomic
    from sitl.sim import SimConfig, Simulation, autopilot_names
    from sitl.world import World, load_world

    try:
        autopilots = tuple(autopilot_names(args.autopilot, args.drones))
    except ValueError as exc:
        parser.error(str(exc))
    try:
        airframe = load_airframe(args.airframe)
        world = load_world(args.world) if args.world else World()
    except SitlError as exc:
        sys.stderr.write(f"{prog}: error: {exc}\n")
        return EXIT_USAGE
    origin = geo.Origin(*args.origin) if args.origin else geo.Origin(*geo.DEFAULT_ORIGIN)
    if not (-90 <= origin.lat_deg <= 90 and -180 <= origin.lon_deg <= 180):
        parser.error(f"argument --origin: latitude/longitude out of range: {origin.lat_deg},{origin.lon_deg}")
    config = SimConfig(
        drones=args.drones,
        autopilots=autopilots,
        origin=origin,
        spacing_m=args.spacing,
        airframe=airframe,
        world=world,
        wind_mean_ned_mps=args.wind,
        gust_std_mps=args.gusts,
        seed=args.seed,
        first_sysid=args.sysid_start,
        network_size=args.network_size,
    )
    sim = Simulation(config)
    for name, value in args.param:
        known = [v for v in sim.vehicles if name in v.params]
        if not known:
            parser.error(f"argument --param: no vehicle has a parameter named {name}")
        for v in known:
            if not v.params.set(name, value):
                d = v.params.by_name(name)[1]  # type: ignore[index]
                parser.error(f"argument --param: {name}={value:g} outside [{d.minimum:g}, {d.maximum:g}]")
    ports = Ports(
        host=args.gcs_host,
        gcs_port=args.gcs_port,
        api_base_port=args.api_base_port,
        gcs_local_base=args.gcs_local_base,
        api_local_base=args.api_local_base,
        signing_key=signing_key(args.signing_key) if args.signing_key else None,
        api_streams=not args.no_api_streams,
    )
    try:
        fleet = Fleet(sim, ports)
    except OSError as exc:
        sys.stderr.write(
            f"{prog}: error: cannot open the vehicle UDP ports ({exc.strerror}); "
            "another SITL may be running, or use --gcs-local-base 0 --api-local-base 0\n"
        )
        return 1
    runner = Runner(sim, fleet, speed=None if args.lockstep else args.speed, status=None if args.quiet else sys.stderr)

    def stop(signum: int, frame: object) -> None:
        runner.stop_requested = True

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    if not args.quiet:
        gcs = (
            f"GCS port {args.gcs_port}"
            if networks == 1
            else f"{networks} networks of {args.network_size} on GCS ports "
            f"{args.gcs_port}..{args.gcs_port + networks - 1}"
        )
        sys.stderr.write(
            f"{prog}: {args.drones} x {','.join(sorted(set(autopilots)))} on {args.gcs_host}: "
            f"{gcs}, API ports {args.api_base_port}..{args.api_base_port + args.drones - 1}\n"
        )
    try:
        stats = runner.run(args.duration)
    finally:
        fleet.close()
    if not args.quiet:
        sys.stderr.write("\n")
    if args.summary is not None:
        write_json_atomic(args.summary, summary(sim, fleet, stats))
    return 0
