"""Linear handling analysis and open-loop step responses of the 2-DOF models. No I/O."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from espsim.dbc.units import KPH_PER_MPS
from espsim.plant.models import BilinearBicycle, Inputs, LinearBicycle, bicycle_matrices
from espsim.plant.vehicle import Vehicle


def kph_to_mps(kph: float) -> float:
    return kph / KPH_PER_MPS


def characteristic_speed(vehicle: Vehicle) -> float | None:
    """√(L / Kus) for an understeering vehicle (the speed of highest yaw-rate gain), m/s."""
    k = vehicle.understeer_gradient
    return math.sqrt(vehicle.wheelbase_m / k) if k > 0 else None


def critical_speed(vehicle: Vehicle) -> float | None:
    """√(−L / Kus) for an oversteering vehicle (above it the linear model is unstable), m/s."""
    k = vehicle.understeer_gradient
    return math.sqrt(-vehicle.wheelbase_m / k) if k < 0 else None


def state_matrix(vehicle: Vehicle, speed_mps: float) -> np.ndarray:
    """A of the linear bicycle at ``speed_mps`` for x = [vy, r]."""
    b, t = vehicle.body, vehicle.tires
    a_matrix, _, _ = bicycle_matrices(
        b.mass_kg,
        b.yaw_inertia_kgm2,
        b.cg_to_front_axle_m,
        b.cg_to_rear_axle_m,
        t.front_axle_cornering_stiffness_n_per_rad,
        t.rear_axle_cornering_stiffness_n_per_rad,
        speed_mps,
    )
    return np.array(a_matrix)


def poles(vehicle: Vehicle, speed_mps: float) -> list[complex]:
    """Eigenvalues of A, sorted by imaginary part (descending), 1/s."""
    eig = np.linalg.eigvals(state_matrix(vehicle, speed_mps))
    return sorted((complex(e) for e in eig), key=lambda z: (-z.imag, z.real))


@dataclass(frozen=True)
class Response:
    """Sampled open-loop response of a 2-DOF model to a constant steer."""

    model: str
    speed_kph: float
    t: np.ndarray
    vy: np.ndarray
    """lateral velocity, m/s"""
    r: np.ndarray
    """yaw rate, rad/s"""
    ay: np.ndarray
    """body-frame lateral acceleration v̇y + vx·r, m/s²"""
    x: np.ndarray
    y: np.ndarray
    alpha_f: np.ndarray
    alpha_r: np.ndarray


def step_response(
    vehicle: Vehicle,
    model: str,
    speed_kph: float,
    delta_rad: float = 0.04,
    duration_s: float = 10.0,
    dt: float = 0.01,
) -> Response:
    """Constant road-wheel angle from t = 0 (the seed-000 manoeuvre), RK4 at ``dt``."""
    sim = {"linear": LinearBicycle, "bilinear": BilinearBicycle}[model](vehicle)
    vx = kph_to_mps(speed_kph)
    state = sim.initial_state(vx)
    u = Inputs(steer_rad=delta_rad)
    n = round(duration_s / dt) + 1
    rows = np.zeros((n, 7))
    for i in range(n):
        af, ar = sim.slip_angles(vx, state.vy, state.r, delta_rad)
        _, _, ay = sim.derivatives(vx, state.vy, state.r, delta_rad, 0.0)
        rows[i] = (state.vy, state.r, ay, state.x, state.y, af, ar)
        state = sim.step(state, u, dt)
    t = np.arange(n) * dt
    return Response(model, speed_kph, t, *(rows[:, j] for j in range(7)))
