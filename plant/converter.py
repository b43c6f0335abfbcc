"""The torque converter between the engine and the gearbox. Pure, plain floats.

A fluid coupling with torque multiplication (no lock-up clutch), from the speed ratio
SR = ω_t / n (turbine over engine speed, rad/s):

- **Pump (engine-side) torque** T_p = C(SR)·n², with the capacity C = C₀ (from the stall
  K-factor K: n_rpm = K·√T_p at SR = 0, so C₀ = (30/π)² / K²) up to the coupling point SR_c,
  then linearly to 0 at SR = 1 (no torque without slip).
- **Turbine torque** T_t = TR(SR)·T_p: the torque ratio TR falls linearly from
  ``stall_torque_ratio`` at SR = 0 to 1 at SR_c and stays 1 above it.
- **Overrun** (SR > 1, the wheels drive the engine: engine braking): the roles swap,
  T_p = T_t = −C(1/SR)·ω_t², TR = 1.
- **Rolling back** (ω_t < 0) is taken as stall (SR = 0).

Continuous in n and ω_t; :func:`converter` also gives the two partial derivatives the
semi-implicit steps need (the engine's ∂T_p/∂n ≥ 0 and the turbine's −∂T_t/∂ω_t ≥ 0).
"""

from __future__ import annotations

from typing import NamedTuple

RPM_SQUARED = (30.0 / 3.141592653589793) ** 2
"""(rpm per rad/s)²: C₀ = RPM_SQUARED / K² in N·m/(rad/s)²."""


class ConverterTorques(NamedTuple):
    """The converter's torques (N·m) and their slopes at one pair of speeds."""

    pump_nm: float
    """T_p: the load on the engine."""
    turbine_nm: float
    """T_t: the torque into the gearbox."""
    pump_slope: float
    """∂T_p/∂n, N·m·s/rad (≥ 0): how the load grows with the engine speed."""
    turbine_damping: float
    """−∂T_t/∂ω_t, N·m·s/rad (≥ 0): how the torque falls as the turbine speeds up."""


def capacity_at_stall(k_factor: float) -> float:
    """C₀ (N·m per (rad/s)²) of a converter with stall K-factor ``k_factor`` (rpm/√(N·m))."""
    return RPM_SQUARED / (k_factor * k_factor)


def converter(
    engine: float, turbine: float, c0: float, stall_ratio: float, coupling: float
) -> ConverterTorques:
    """Pump and turbine torque at engine speed ``engine`` and turbine speed ``turbine``
    (rad/s; the engine turns forwards, > 0) for capacity ``c0``, stall torque ratio
    ``stall_ratio`` and coupling point ``coupling`` (0 < SR_c < 1)."""
    n = engine
    fade = c0 / (1.0 - coupling)  # the capacity's slope above the coupling point, per unit SR
    if turbine <= 0.0:  # stall (or rolling back)
        pump = c0 * n * n
        turbine_nm = stall_ratio * pump
        slope = (stall_ratio - 1.0) / coupling * c0 * n if turbine == 0.0 else 0.0
        return ConverterTorques(pump, turbine_nm, 2.0 * c0 * n, slope)
    if turbine <= n:
        sr = turbine / n
        if sr < coupling:  # converter range: full capacity, torque multiplied
            pump = c0 * n * n
            k = (stall_ratio - 1.0) / coupling
            return ConverterTorques(pump, (stall_ratio - k * sr) * pump, 2.0 * c0 * n, k * c0 * n)
        # coupling range: TR = 1, capacity falls to 0 at SR = 1
        pump = fade * (n * n - n * turbine)
        return ConverterTorques(pump, pump, fade * (2.0 * n - turbine), fade * n)
    # overrun: the turbine drives the pump; the capacity as a function of n / ω_t
    w = turbine
    if n >= coupling * w:
        pump = -fade * (w * w - n * w)
        return ConverterTorques(pump, pump, fade * w, fade * (2.0 * w - n))
    pump = -c0 * w * w
    return ConverterTorques(pump, pump, 0.0, 2.0 * c0 * w)
