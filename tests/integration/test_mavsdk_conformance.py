"""MAVSDK, an independent MAVLink implementation, flies the SITL unchanged.

Three vehicles, one MAVSDK instance per vehicle on its API port: health, takeoff altitude,
arm, takeoff to 5 m, offboard, a 10 m square with position setpoints and again with velocity
setpoints, land, disarm. MAVSDK's own telemetry must put every vehicle within 0.5 m of every
target. Once for the PX4 flavour and once for the ArduPilot flavour.
"""

from __future__ import annotations

import asyncio
import math

import pytest

mavsdk = pytest.importorskip("mavsdk.asyncio")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw, VelocityNedYaw  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import LandedState, TelemetryAsync  # noqa: E402

from .sitl_process import run_sitl  # noqa: E402

pytestmark = [pytest.mark.integration, pytest.mark.mavsdk, pytest.mark.timeout(240)]

SPEED = 2.0  # simulated seconds per wall second
TOLERANCE_M = 0.5
ALTITUDE_M = 5.0
SIDE_M = 10.0


async def _until(predicate, timeout_s: float, period_s: float = 0.05):  # type: ignore[no-untyped-def]
    deadline = asyncio.get_running_loop().time() + timeout_s
    while True:
        result = await predicate()
        if result:
            return result
        if asyncio.get_running_loop().time() > deadline:
            raise AssertionError("timed out")
        await asyncio.sleep(period_s)


async def _ned(tel: TelemetryAsync) -> tuple[float, float, float]:
    pv = await tel.position_velocity_ned()
    return pv.position.north_m, pv.position.east_m, pv.position.down_m


async def _settled_at(tel: TelemetryAsync, target: tuple[float, float, float], timeout_s: float) -> float:
    """Wait until within tolerance and slow; return the final distance (MAVSDK telemetry)."""

    async def close() -> float | None:
        pv = await tel.position_velocity_ned()
        p, v = pv.position, pv.velocity
        d = math.dist((p.north_m, p.east_m, p.down_m), target)
        speed = math.hypot(v.north_m_s, v.east_m_s, v.down_m_s)
        return d if d < TOLERANCE_M * 0.6 and speed < 0.3 else None

    await _until(close, timeout_s)
    await asyncio.sleep(0.5)
    return math.dist(await _ned(tel), target)


async def _fly_one(port: int, flavour: str) -> dict[str, float]:
    mav = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        await mav.add_any_connection(f"udpin://0.0.0.0:{port}")
        drone = await mav.first_autopilot(timeout_s=15.0)
        assert drone is not None, "no autopilot discovered"
        action, tel, off = ActionAsync(drone), TelemetryAsync(drone), OffboardAsync(drone)

        async def healthy() -> bool:
            h = await tel.health()
            return bool(h.is_global_position_ok and h.is_home_position_ok and h.is_armable)

        await _until(healthy, 20.0, 0.2)
        await action.set_takeoff_altitude(ALTITUDE_M)
        assert await action.get_takeoff_altitude() == pytest.approx(ALTITUDE_M)
        await action.arm()
        await action.takeoff()

        async def at_altitude() -> bool:
            return (await tel.position()).relative_altitude_m > ALTITUDE_M - 0.3

        await _until(at_altitude, 30.0)
        n0, e0, _ = await _ned(tel)
        errors: dict[str, float] = {}
        errors["takeoff"] = abs((await _ned(tel))[2] + ALTITUDE_M)

        # Position square.
        await off.set_position_ned(PositionNedYaw(n0, e0, -ALTITUDE_M, 0.0))
        await asyncio.sleep(1.5 / SPEED + 0.3)  # setpoints stream > 2 Hz for >= 1 s before OFFBOARD
        await off.start()
        corners = [(SIDE_M, 0.0), (SIDE_M, SIDE_M), (0.0, SIDE_M), (0.0, 0.0)]
        for k, (dn, de) in enumerate(corners):
            target = (n0 + dn, e0 + de, -ALTITUDE_M)
            await off.set_position_ned(PositionNedYaw(*target, 0.0))
            errors[f"position corner {k}"] = await _settled_at(tel, target, 30.0)

        # Velocity square: the test closes the loop on MAVSDK's telemetry.
        for k, (dn, de) in enumerate(corners):
            target = (n0 + dn, e0 + de, -ALTITUDE_M)

            async def steer(target: tuple[float, float, float] = target) -> bool:
                pv = await tel.position_velocity_ned()
                p, v = pv.position, pv.velocity
                err = (target[0] - p.north_m, target[1] - p.east_m, target[2] - p.down_m)
                dist = math.hypot(*err)
                speed = min(3.0, 0.8 * dist)
                cmd = [e / dist * speed if dist > 1e-6 else 0.0 for e in err]
                await off.set_velocity_ned(VelocityNedYaw(cmd[0], cmd[1], cmd[2], 0.0))
                return dist < 0.15 and math.hypot(v.north_m_s, v.east_m_s, v.down_m_s) < 0.2

            await _until(steer, 40.0, 0.05)
            await off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
            await asyncio.sleep(0.5)
            errors[f"velocity corner {k}"] = math.dist(await _ned(tel), target)

        await off.stop()
        await action.land()

        async def on_ground() -> bool:
            return (await tel.landed_state()) == LandedState.ON_GROUND

        await _until(on_ground, 60.0, 0.2)
        await action.disarm()

        async def disarmed() -> bool:
            return not await tel.armed()

        await _until(disarmed, 10.0, 0.1)
        errors["landed altitude"] = abs((await tel.position()).relative_altitude_m)
        return errors
    finally:
        mav.destroy()


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
async def test_mavsdk_flies_three_vehicles(flavour: str, capsys: pytest.CaptureFixture[str]) -> None:
    with run_sitl(3, flavour, speed=SPEED) as sitl:
        results = await asyncio.gather(*(_fly_one(sitl.api_base_port + i, flavour) for i in range(3)))
        assert sitl.proc.poll() is None, "SITL exited"
    worst = max(max(e.values()) for e in results)
    with capsys.disabled():
        print(f"\n  MAVSDK {flavour}: 3 vehicles, 10 targets each, worst distance {worst:.3f} m")
    for errors in results:
        assert len(errors) == 10
        for name, error in errors.items():
            assert error < TOLERANCE_M, f"{flavour} {name}: {error:.2f} m"
