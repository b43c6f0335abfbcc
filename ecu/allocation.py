"""Brake allocation: a desired yaw moment → four wheel pressures (FL, FR, RL, RR), bar.

Oversteer (the moment opposes the rotation): the outer front first (``oversteer_front_share``
1.0). Braking it costs the front lateral force, which helps: the car yaws less. The outer rear
comes in only for what the outer front cannot give at its cap (μ·Fz, or the pressure limit):
its tire is the saturated one in oversteer, and braking it takes lateral force from the axle
that is already sliding, so it is used last and capped at μ·Fz·(1 − lateral reserve).
Understeer (the moment adds to it): mostly the inner rear, some inner front, each capped at
μ·Fz·(1 − lateral reserve). What a capped wheel cannot give moves to the other wheel of the
same side.
"""

from __future__ import annotations

import math

from espsim.dbc.units import GRAVITY
from espsim.ecu.calibration import Allocation, NominalVehicle

Wheels = tuple[float, float, float, float]
ZERO4: Wheels = (0.0, 0.0, 0.0, 0.0)
MIN_LEVER_M = 1e-3
"""m: a wheel whose lever is shorter (or of the wrong sign) does not brake for this moment."""


def wheel_loads(vehicle: NominalVehicle, ax: float, ay: float) -> Wheels:
    """Nominal wheel loads with load transfer from the measured accelerations, N."""
    m, h = vehicle.mass_kg, vehicle.cg_height_m
    length = vehicle.wheelbase_m
    front = m * GRAVITY * vehicle.cg_to_rear_axle_m / length / 2.0
    rear = m * GRAVITY * vehicle.cg_to_front_axle_m / length / 2.0
    lon = m * ax * h / length / 2.0
    lat = m * ay * h / vehicle.track_width_m / 2.0
    return (
        max(0.0, front - lon - lat),
        max(0.0, front - lon + lat),
        max(0.0, rear + lon - lat),
        max(0.0, rear + lon + lat),
    )


def yaw_levers(vehicle: NominalVehicle, delta: float) -> Wheels:
    """Yaw moment per newton of brake force at each wheel, m (left wheels positive).

    A front wheel's brake force points back along the steered wheel: lever y·cosδ − a·sinδ.
    """
    t = vehicle.track_width_m / 2.0
    a = vehicle.cg_to_front_axle_m
    c, s = math.cos(delta), math.sin(delta)
    return (t * c - a * s, -t * c - a * s, t, -t)


def torque_gains(vehicle: NominalVehicle) -> Wheels:
    """Brake torque per bar at each wheel, N·m/bar."""
    f, r = vehicle.front_torque_gain_nm_per_bar, vehicle.rear_torque_gain_nm_per_bar
    return (f, f, r, r)


def allocate(
    mz: float,
    oversteer: bool,
    delta: float,
    ax: float,
    ay: float,
    mu: float,
    vehicle: NominalVehicle,
    cal: Allocation,
) -> Wheels:
    """Wheel pressure targets that produce yaw moment ``mz`` (N·m) within the friction caps."""
    if mz == 0.0:
        return ZERO4
    front, rear = (0, 2) if mz > 0 else (1, 3)  # positive moment: brake the left side
    share_front = cal.oversteer_front_share if oversteer else 1.0 - cal.understeer_rear_share
    loads = wheel_loads(vehicle, ax, ay)
    sign = 1.0 if mz > 0 else -1.0
    all_levers = yaw_levers(vehicle, delta)
    levers = [all_levers[front] * sign, all_levers[rear] * sign]
    gains = torque_gains(vehicle)
    radius = vehicle.wheel_radius_m
    caps = [  # friction, and the force the pressure limit allows
        min(
            mu * loads[front] * (1.0 if oversteer else 1.0 - cal.lateral_reserve),
            cal.max_pressure_bar * gains[front] / radius,
        ),
        min(
            mu * loads[rear] * (1.0 - cal.lateral_reserve),
            cal.max_pressure_bar * gains[rear] / radius,
        ),
    ]
    shares = (share_front, 1.0 - share_front)
    need = abs(mz)
    forces = [0.0, 0.0]
    for k in (0, 1):
        if levers[k] > MIN_LEVER_M:
            forces[k] = min(need * shares[k] / levers[k], caps[k])
    missing = need - forces[0] * levers[0] - forces[1] * levers[1]
    for k in (0, 1):  # what a capped wheel cannot give goes to the other wheel of the side
        if missing > 1e-9 and levers[k] > MIN_LEVER_M:
            extra = min(missing / levers[k], caps[k] - forces[k])
            forces[k] += extra
            missing -= extra * levers[k]
    pressures = [0.0, 0.0, 0.0, 0.0]
    for wheel, force in zip((front, rear), forces, strict=True):
        pressures[wheel] = min(cal.max_pressure_bar, force * radius / gains[wheel])
    return (pressures[0], pressures[1], pressures[2], pressures[3])


def brake_yaw_moment(pressures: Wheels, delta: float, vehicle: NominalVehicle) -> float:
    """Yaw moment the (measured) wheel pressures produce, N·m, without friction limits."""
    levers = yaw_levers(vehicle, delta)
    gains = torque_gains(vehicle)
    radius = vehicle.wheel_radius_m
    return sum(p * g / radius * lever for p, g, lever in zip(pressures, gains, levers, strict=True))


def rate_limit(previous: Wheels, target: Wheels, dt: float, build: float, release: float) -> Wheels:
    """Move each requested pressure towards its target at most ``build``/``release`` bar/s."""
    up, down = build * dt, release * dt
    return tuple(  # type: ignore[return-value]
        min(t, p + up) if t > p else max(t, p - down) for p, t in zip(previous, target, strict=True)
    )


Flags = tuple[bool, bool, bool, bool]
"""One flag per wheel, FL FR RL RR."""

NO_WHEEL: Flags = (False, False, False, False)

DRIVER_BRAKING_BAR = 2.0
"""bar: a master-cylinder reading below this is sensor noise, not the driver braking (4σ of
the packaged vehicles' 0.5 bar pressure-sensor noise)."""


def driver_pressure(master_bar: float | None) -> float:
    """The driver's brake pressure, bar: the master-cylinder reading, or 0 when it is None (not
    received) or below :data:`DRIVER_BRAKING_BAR` (sensor noise)."""
    return master_bar if master_bar is not None and master_bar >= DRIVER_BRAKING_BAR else 0.0


def brake_request(own: Wheels, master_bar: float | None) -> tuple[Flags, Wheels]:
    """What the ESP asks of the hydraulic unit: it controls the wheels it brakes (its own
    pressure > 0), each with target max(master-cylinder pressure, its own pressure), so it only
    adds to what the driver applies; every other wheel is left to the driver (target 0, ignored
    by the HCU). ``master_bar`` None (not received) or below :data:`DRIVER_BRAKING_BAR`: the
    driver is not braking. Units: bar."""
    if own == ZERO4:
        return NO_WHEEL, ZERO4
    m = driver_pressure(master_bar)
    p0, p1, p2, p3 = own
    return (
        (p0 > 0.0, p1 > 0.0, p2 > 0.0, p3 > 0.0),
        (
            max(m, p0) if p0 > 0.0 else 0.0,
            max(m, p1) if p1 > 0.0 else 0.0,
            max(m, p2) if p2 > 0.0 else 0.0,
            max(m, p3) if p3 > 0.0 else 0.0,
        ),
    )
