"""The state and inputs every vehicle model shares (ISO 8855 axes: x forward, y left, z up)."""

from __future__ import annotations

from typing import NamedTuple

Wheels = tuple[float, float, float, float]
"""One value per wheel, in the order FL, FR, RL, RR."""

WHEEL_NAMES = ("FL", "FR", "RL", "RR")
ZERO4: Wheels = (0.0, 0.0, 0.0, 0.0)


class VehicleState(NamedTuple):
    """Body-frame velocities, world pose, wheel spin and the last body accelerations."""

    vx: float
    """Longitudinal velocity, m/s."""
    vy: float
    """Lateral velocity, m/s (positive to the left)."""
    r: float
    """Yaw rate, rad/s (positive counter-clockwise)."""
    x: float
    """World position X, m."""
    y: float
    """World position Y, m."""
    psi: float
    """Heading ψ, rad."""
    omega: Wheels
    """Wheel spin rates, rad/s, FL FR RL RR."""
    ax: float = 0.0
    """Body-frame longitudinal specific force of the last step, m/s²: what an accelerometer
    reads (v̇x − vy·r on a flat road; minus gravity's in-plane component on a slope)."""
    ay: float = 0.0
    """Body-frame lateral specific force of the last step, m/s² (v̇y + vx·r on a flat road)."""
    tire_slip: tuple[float, ...] = ()
    """The lagged slips the magic-formula tires see (relaxation): κ' FL FR RL RR, then
    tan α' (ISO: vy/|vx| of the wheel) FL FR RL RR; empty = none yet (start from the wheels'
    slips). The other models leave it empty."""

    @property
    def side_slip(self) -> float:
        """Side-slip angle β = atan2(vy, vx), rad, in (−π, π]: beyond ±π/2 the car travels
        backwards; 0 below 1 cm/s (at rest the direction of travel is undefined)."""
        import math

        vx, vy = self.vx, self.vy
        if abs(vx) + abs(vy) < 0.01:
            return 0.0
        return math.atan2(vy, vx)


class Driveline(NamedTuple):
    """The engaged driveline on the driven wheels for one step (:mod:`plant.drivetrain`).

    The driveline turns at ω_d = Σ shares[i]·ω_i (the open differentials' carrier, in wheel
    speed) with inertia ``inertia_kgm2``; ``torque_nm`` drives it and passes on through the
    differentials as shares[i]·T to each wheel (T: the torque the driveline passes on)."""

    shares: Wheels
    """Each wheel's share of the driveline's torque (summing to 1; 0: not driven)."""
    torque_nm: float
    """Torque into the driveline at the wheels' speed (the converter's, × ratio × efficiency)."""
    damping_nm_s_per_rad: float
    """−∂torque/∂ω_d (≥ 0): how the torque falls as the driveline speeds up."""
    inertia_kgm2: float
    """The driveline's inertia at the wheels' speed (kg·m²)."""


class Inputs(NamedTuple):
    """What acts on the vehicle during one step."""

    steer_rad: float = 0.0
    """Front road-wheel angle δ, rad (positive to the left)."""
    yaw_moment_nm: float = 0.0
    """External yaw moment, N·m (in addition to what the brakes produce)."""
    brake_bar: Wheels = ZERO4
    """Wheel brake pressures, bar."""
    mu: Wheels | None = None
    """Tire-road friction per wheel; None = the vehicle's default road."""
    drive_nm: Wheels = ZERO4
    """Drive torque at each wheel from the drivetrain, N·m (positive drives forwards)."""
    grade: float = 0.0
    """Road slope along world X, rise over run (0.05 = 5 % uphill towards +X)."""
    bank: float = 0.0
    """Road cross slope along world Y, rise over run (positive: the +Y side, left at ψ = 0,
    is higher)."""
    driveline: Driveline | None = None
    """The engaged driveline (its inertia couples the driven wheels; ``drive_nm`` is then its
    static torque split, for the record); None: each wheel takes its ``drive_nm``."""


def new_state(
    vx: float,
    vy: float,
    r: float,
    x: float,
    y: float,
    psi: float,
    omega: Wheels,
    ax: float,
    ay: float,
    tire_slip: tuple[float, ...],
) -> VehicleState:
    """``VehicleState(...)`` with every field, for compiled per-step code: a NamedTuple's own
    ``__new__`` is an interpreted lambda (about 0.3 µs a call from compiled code), this is the
    ``tuple.__new__`` that lambda calls."""
    return tuple.__new__(VehicleState, (vx, vy, r, x, y, psi, omega, ax, ay, tire_slip))


def new_inputs(
    steer_rad: float,
    yaw_moment_nm: float,
    brake_bar: Wheels,
    mu: Wheels | None,
    drive_nm: Wheels,
    grade: float,
    bank: float,
    driveline: Driveline | None,
) -> Inputs:
    """``Inputs(...)`` with every field, as :func:`new_state` for the state."""
    return tuple.__new__(
        Inputs, (steer_rad, yaw_moment_nm, brake_bar, mu, drive_nm, grade, bank, driveline)
    )
