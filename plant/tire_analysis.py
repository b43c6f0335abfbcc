"""Tire curves of a magic-formula vehicle at its static axle loads (``espsim analyze --tires``).

Pure: no I/O. Forces are those the four-wheel model uses (a left-hand tire, on the vehicle's
road friction): longitudinal ``Fx(κ)`` driving (κ > 0), lateral the side force at the model's
slip angle α (positive α: the wheel points left of its velocity; the force is then positive,
to the left; ISO ``Fy`` at ``−α``).
"""

from __future__ import annotations

import math
from typing import Any

from espsim.dbc.units import GRAVITY
from espsim.plant.tires.wheel import WheelTire, reference_load_n
from espsim.plant.vehicle import Vehicle

KAPPA_STEPS = 100
"""Slip ratio samples 0…1 (step 0.01)."""
ALPHA_STEPS = 60
"""Slip angle samples 0…30° (step 0.5°)."""
_FINE = 3000
"""Samples of the fine search for the peaks."""


def static_wheel_loads(vehicle: Vehicle) -> tuple[float, float]:
    """(front, rear) static load of one wheel, N."""
    b = vehicle.body
    length = b.cg_to_front_axle_m + b.cg_to_rear_axle_m
    weight = b.mass_kg * GRAVITY
    return weight * b.cg_to_rear_axle_m / length / 2.0, weight * b.cg_to_front_axle_m / length / 2.0


def wheel_tire(vehicle: Vehicle) -> WheelTire:
    """The left-hand tire of a magic-formula vehicle; ValueError for the other models."""
    if vehicle.tire_model is None:
        raise ValueError(
            f"vehicle {vehicle.name}: lateral_model = {vehicle.tires.lateral_model!r} has no "
            "tire file (tires.tir_file is read for 'magic-formula' only)"
        )
    return WheelTire(vehicle.tire_model, reference_load_n=reference_load_n(vehicle.body.mass_kg))


def longitudinal(tire: WheelTire, fz: float, mu: float, kappa: float) -> float:
    """Fx (N) at slip ratio ``kappa`` without side slip."""
    return tire.evaluate(kappa, 0.0, fz, mu)[0]


def lateral(tire: WheelTire, fz: float, mu: float, alpha_rad: float, kappa: float = 0.0) -> float:
    """Side force (N) at the model's slip angle ``alpha_rad`` (and slip ratio ``kappa``)."""
    return tire.evaluate(kappa, -math.tan(alpha_rad), fz, mu)[1]


def curves(tire: WheelTire, fz: float, mu: float) -> dict[str, Any]:
    """``load_n``, ``longitudinal`` ([κ, Fx] for κ 0…1), ``lateral`` ([α°, Fy] for 0…30°)."""
    kappas = [i / KAPPA_STEPS for i in range(KAPPA_STEPS + 1)]
    angles = [30.0 * i / ALPHA_STEPS for i in range(ALPHA_STEPS + 1)]
    return {
        "load_n": fz,
        "longitudinal": [[k, longitudinal(tire, fz, mu, k)] for k in kappas],
        "lateral": [[a, lateral(tire, fz, mu, math.radians(a))] for a in angles],
    }


def figures(tire: WheelTire, fz: float, mu: float) -> dict[str, float]:
    """Cornering and slip stiffness per load, the peaks and where they are, the locked wheel."""
    eps = 1e-5
    c_alpha = (lateral(tire, fz, mu, eps) - lateral(tire, fz, mu, -eps)) / (2 * eps)
    c_kappa = (longitudinal(tire, fz, mu, eps) - longitudinal(tire, fz, mu, -eps)) / (2 * eps)
    fx = [(longitudinal(tire, fz, mu, i / _FINE), i / _FINE) for i in range(_FINE + 1)]
    fy = [
        (lateral(tire, fz, mu, math.radians(30.0 * i / _FINE)), 30.0 * i / _FINE)
        for i in range(_FINE + 1)
    ]
    fx_peak, kappa_peak = max(fx)
    fy_peak, alpha_peak = max(fy)
    return {
        "cornering_stiffness_per_load_per_rad": c_alpha / fz,
        "slip_stiffness_per_load": c_kappa / fz,
        "peak_slip_angle_deg": alpha_peak,
        "peak_lateral_mu": fy_peak / fz,
        "peak_slip_ratio": kappa_peak,
        "peak_longitudinal_mu": fx_peak / fz,
        "locked_to_peak_ratio": longitudinal(tire, fz, mu, 1.0) / fx_peak,
    }


def tire_analysis(vehicle: Vehicle) -> dict[str, Any]:
    """The JSON of ``espsim analyze --tires``: ``tires`` → ``front``/``rear`` → ``load_n``,
    ``longitudinal``, ``lateral``; ``tire_figures`` → ``front``/``rear`` → :func:`figures`."""
    tire = wheel_tire(vehicle)
    mu = vehicle.road.mu
    front, rear = static_wheel_loads(vehicle)
    source = vehicle.tire_model.source if vehicle.tire_model is not None else ""
    return {
        "vehicle": vehicle.name,
        "tir_file": source,
        "road_mu": mu,
        "tires": {"front": curves(tire, front, mu), "rear": curves(tire, rear, mu)},
        "tire_figures": {"front": figures(tire, front, mu), "rear": figures(tire, rear, mu)},
    }


def peak_braking_mu(vehicle: Vehicle, mu: float) -> float:
    """The tires' longitudinal peak friction coefficient on road friction ``mu`` at the static
    wheel loads, the axles weighted by load: the best a braking car can average."""
    tire = wheel_tire(vehicle)
    front, rear = static_wheel_loads(vehicle)
    peak_f = figures(tire, front, mu)["peak_longitudinal_mu"]
    peak_r = figures(tire, rear, mu)["peak_longitudinal_mu"]
    return (peak_f * front + peak_r * rear) / (front + rear)


def ideal_stopping_distance(vehicle: Vehicle, mu: float, speed_mps: float) -> float:
    """v² / (2·μ_peak·g), m: the stop at the tires' peak (:func:`peak_braking_mu`)."""
    return speed_mps**2 / (2.0 * peak_braking_mu(vehicle, mu) * GRAVITY)
