"""``gs bench sitl``: real-time factor of the bundled SITL with full telemetry.

For each fleet size N the simulator runs in lockstep (as fast as one core allows) with every
vehicle armed and hovering and every default MAVLink stream going out over loopback UDP to
sockets that are bound but never read (so the kernel, not a reader, absorbs them). The
real-time factor is simulated seconds per wall second; beside it stand the cost of the raw
physics step and of the controller alone. A separate figure times a 60 s, four-vehicle flight
in lockstep.
"""

from __future__ import annotations

import math
import socket
import time
from contextlib import ExitStack
from dataclasses import dataclass
from typing import Any

import numpy as np

from groundstation.bench.stats import Figure, table

DEFAULT_SIZES = (1, 4, 16, 64, 256)


@dataclass
class SitlResult:
    n: int
    rtf: Figure
    messages_per_s: float
    datagrams_per_s: float
    physics_step_us: Figure
    control_step_us: Figure


def _sinks(stack: ExitStack, count: int) -> list[int]:
    """Bound, never-read UDP sockets with tiny buffers: receivers that cost the sender nothing."""
    ports = []
    for _ in range(count):
        s = stack.enter_context(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        s.bind(("127.0.0.1", 0))
        ports.append(s.getsockname()[1])
    return ports


def _hovering_fleet(n: int, stack: ExitStack) -> tuple[Any, Any]:
    from sitl.endpoint import Fleet, Ports
    from sitl.sim import SimConfig, Simulation

    sim = Simulation(SimConfig(drones=n, autopilots=("px4",), spacing_m=4.0))
    gcs_port = _sinks(stack, 1)[0]
    # API ports must be consecutive: probe for a free block and bind sinks on it.
    fleet = None
    for base in range(30000, 60000 - n, max(n, 1) + 7):
        try:
            with ExitStack() as probe:
                for k in range(n):
                    s = probe.enter_context(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
                    s.bind(("127.0.0.1", base + k))
        except OSError:
            continue
        for k in range(n):
            s = stack.enter_context(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            s.bind(("127.0.0.1", base + k))
        fleet = Fleet(sim, Ports(gcs_port=gcs_port, api_base_port=base, gcs_local_base=0, api_local_base=0))
        break
    assert fleet is not None, "no free block of UDP ports"
    stack.callback(fleet.close)
    for v in sim.vehicles:
        v.params.set("MIS_TAKEOFF_ALT", 5.0)
        v.params.set("COM_DISARM_PRFLT", -1.0)
        v.command(400, [1, 0, 0, 0, 0, 0, 0], None)
        v.command(22, [math.nan] * 7, None)
    sim.run(6.0)  # climb to the hover
    return sim, fleet


def _time_cores(n: int, repeat: int, steps: int = 200) -> tuple[Figure, Figure]:
    from sitl.airframe import load_airframe
    from sitl.control import CascadeController, ControlGains, Setpoints
    from sitl.physics import initial_state, step

    af = load_airframe()
    state = initial_state(np.column_stack([np.arange(n) * 4.0, np.zeros(n), np.full(n, -5.0)]), np.zeros(n), af)
    cmd = np.full((n, 4), af.hover_thrust_frac)
    ctrl = CascadeController(af, ControlGains(n))
    sp = Setpoints(n)
    sp.pos[:] = state.pos_ned_m
    active = np.ones(n, bool)
    phys, control = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(steps):
            step(state, cmd, af, 0.004)
        phys.append((time.perf_counter() - t0) / steps * 1e6)
        t0 = time.perf_counter()
        for k in range(steps):
            if k % 5 == 0:
                ctrl.update_position(state, sp, 0.02, active)
            ctrl.update_attitude_rates(state, 0.004, active, active)
        control.append((time.perf_counter() - t0) / steps * 1e6)
    return Figure.of(phys), Figure.of(control)


def bench_size(n: int, seconds: float, repeat: int) -> SitlResult:
    rtfs, msgs, grams = [], [], []
    with ExitStack() as stack:
        sim, fleet = _hovering_fleet(n, stack)
        frames = max(1, round(seconds / 0.02))
        for _ in range(repeat):
            tx0 = sum(link.counters.tx_messages for link in fleet.all_links())
            dg0 = sum(link.counters.tx_datagrams for link in fleet.all_links())
            t0 = time.perf_counter()
            for _ in range(frames):
                fleet.receive_all()
                sim.step_frame()
                fleet.send_frame()
            wall = time.perf_counter() - t0
            rtfs.append(frames * 0.02 / wall)
            msgs.append((sum(link.counters.tx_messages for link in fleet.all_links()) - tx0) / (frames * 0.02))
            grams.append((sum(link.counters.tx_datagrams for link in fleet.all_links()) - dg0) / (frames * 0.02))
        assert int(sim.armed.sum()) == n and not sim.landed.any(), "fleet did not stay airborne"
    phys, control = _time_cores(n, repeat)
    return SitlResult(n, Figure.of(rtfs), float(np.median(msgs)), float(np.median(grams)), phys, control)


def bench_lockstep_flight(repeat: int) -> Figure:
    """Wall time of 60 simulated seconds of four vehicles flying, telemetry on."""
    walls = []
    for _ in range(repeat):
        with ExitStack() as stack:
            t0 = time.perf_counter()
            sim, fleet = _hovering_fleet(4, stack)  # includes the 6 s climb
            for k in range(round(54.0 / 0.02)):
                if k % 50 == 0:
                    for v in sim.vehicles:  # a new point every second keeps them manoeuvring
                        a = k / 50 * 0.7
                        sim.sp.pos[v.i] = v.home + np.array([5 * math.cos(a), 5 * math.sin(a), -5.0])
                fleet.receive_all()
                sim.step_frame()
                fleet.send_frame()
            walls.append(time.perf_counter() - t0)
    return Figure.of(walls)


def run(sizes: tuple[int, ...], seconds: float, repeat: int) -> tuple[str, dict[str, Any]]:
    results = [bench_size(n, seconds, repeat) for n in sizes]
    flight = bench_lockstep_flight(repeat)
    rows = [
        [
            str(r.n),
            r.rtf.text(),
            f"{r.messages_per_s:,.0f}",
            f"{r.datagrams_per_s:,.0f}",
            r.physics_step_us.text(".0f"),
            r.control_step_us.text(".0f"),
            f"{1e6 / (250 * r.physics_step_us.median):.0f}",
        ]
        for r in results
    ]
    text = "SITL real-time factor, lockstep, full telemetry over loopback UDP (one core)\n"
    text += table(
        [
            "N",
            "RTF median [min-max]",
            "msgs/s",
            "datagrams/s",
            "physics us/step",
            "control us/step",
            "physics-only RTF",
        ],
        rows,
    )
    text += f"\n\n60 s simulated flight of 4 vehicles, lockstep: {flight.text()} s wall"
    peer_text, peer = run_peer(sizes, repeat, results)
    text += "\n\n" + peer_text
    data = {
        "sizes": [
            {
                "n": r.n,
                "rtf": r.rtf.as_dict(),
                "messages_per_s": r.messages_per_s,
                "datagrams_per_s": r.datagrams_per_s,
                "physics_step_us": r.physics_step_us.as_dict(),
                "control_step_us": r.control_step_us.as_dict(),
            }
            for r in results
        ],
        "lockstep_60s_4_vehicles_wall_s": flight.as_dict(),
        "peer": peer if peer else peer_text,
        "seconds_per_run": seconds,
        "repeat": repeat,
    }
    return text, data


PEER_BUDGET_S = 2.0  # wall time per peer size (few steps at large N: RotorPy steps each vehicle alone)


def peer_rotorpy(n: int, repeat: int) -> tuple[Figure, Figure] | str:
    """RotorPy (``pip install rotorpy``), N Crazyflie quadrotors hovering under its SE(3)
    controller, stepped one by one at the SITL's physics rate (250 Hz): (real-time factor,
    microseconds per vehicle step). A string says why it was skipped."""
    try:
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.vehicles.crazyflie_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError as exc:
        return f"RotorPy not installed (pip install rotorpy): {exc}"
    dt = 0.004
    hover = {"x": np.zeros(3), "x_dot": np.zeros(3), "x_ddot": np.zeros(3), "x_dddot": np.zeros(3),
             "x_ddddot": np.zeros(3), "yaw": 0.0, "yaw_dot": 0.0, "yaw_ddot": 0.0}  # fmt: skip
    np.random.seed(0)  # RotorPy adds motor noise with the global generator
    vehicles = [Multirotor(quad_params) for _ in range(n)]
    controllers = [SE3Control(quad_params) for _ in range(n)]
    states = [dict(v.initial_state) for v in vehicles]

    def steps(count: int, t: float) -> float:
        t0 = time.perf_counter()
        for _ in range(count):
            for k in range(n):
                control = controllers[k].update(t, states[k], hover)
                states[k] = vehicles[k].step(states[k], control, dt)
            t += dt
        return time.perf_counter() - t0

    per_step = steps(2, 0.0) / 2  # warm-up, and the size of a run
    count = max(2, min(250, int(PEER_BUDGET_S / max(repeat, 1) / max(per_step, 1e-9))))
    rtf, us = [], []
    for r in range(repeat):
        wall = steps(count, (r + 1) * count * dt)
        rtf.append(count * dt / wall)
        us.append(wall / (count * n) * 1e6)
    return Figure.of(rtf), Figure.of(us)


def run_peer(sizes: tuple[int, ...], repeat: int, ours: list[SitlResult]) -> tuple[str, list[dict[str, Any]]]:
    rows, data = [], []
    for r in ours:
        peer = peer_rotorpy(r.n, repeat)
        own_rtf = 1e6 / (250 * (r.physics_step_us.median + r.control_step_us.median))
        if isinstance(peer, str):
            return f"Peer simulator: skipped: {peer}", []
        prtf, pus = peer
        rows.append([str(r.n), prtf.text(".3f"), pus.text(".0f"), f"{own_rtf:.1f}", r.rtf.text(),
                     f"{own_rtf / prtf.median:,.0f}x"])  # fmt: skip
        data.append({"n": r.n, "rotorpy_rtf": prtf.as_dict(), "rotorpy_us_per_vehicle_step": pus.as_dict(),
                     "sitl_physics_control_rtf": own_rtf, "sitl_full_rtf": r.rtf.median})  # fmt: skip
    text = "Peer: RotorPy 3 (Crazyflie, SE3Control, solve_ivp per vehicle), 250 Hz steps, hovering, one core\n"
    text += table(["N", "RotorPy RTF", "RotorPy us/vehicle-step", "SITL physics+control RTF", "SITL full RTF",
                   "SITL / RotorPy"], rows)  # fmt: skip
    return text, data
