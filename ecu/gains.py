"""Gain-scheduled LQR at the friction limit: K(vx) from scipy's continuous Riccati solver,
tabled at start-up.

The design model is the car the ESP has to hold: the linear bicycle with both axles at
``cornering_stiffness_scale``·C and the rear axle further scaled by ``limit_rear_stiffness_scale``
(0: the rear tires at their friction limit, where their force no longer grows with slip angle,
which is how the car breaks away). That model is unstable (a saddle: det A = −a·Cf/Iz < 0 at
Cr = 0), so the Riccati solution places a real yaw-rate and side-slip feedback (sedan at 22 m/s:
K = [−6611, 21645] against [−37, 775] on the stable linear car) instead of nudging the poles of a
car that is stable anyway. Over the friction estimate the gains are not scheduled: for the
unstable design model the gain is set by the unstable pole, and R scaled by 1/μ² (Bryson's rule
for a moment authority ∝ μ) moved K by under 2 % between μ 0.2 and 1.0.

Solving the Riccati equation costs ≈ 0.4 ms, so the ECU solves it once per table speed when it
starts and interpolates linearly per cycle.
"""

from __future__ import annotations

import bisect
import dataclasses
import functools
import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgWarning, solve_continuous_are

from espsim.dbc.errors import EspsimError
from espsim.ecu.calibration import Controller, NominalVehicle
from espsim.ecu.model import Bicycle


class GainDesignError(EspsimError, ValueError):
    """The LQR weights give no finite, stabilising gain at some speed."""


def lqr_gain(
    model: Bicycle, vx: float, q_vy: float, q_r: float, r_mz: float
) -> tuple[float, float]:
    """K = R⁻¹ Bᵀ P for x = [vy, r], u = Mz, with P from the continuous algebraic Riccati eq."""
    a, _, b_mz = model.matrices(vx)
    a_m = np.array(a)
    b_m = np.array([[b_mz[0]], [b_mz[1]]])
    where = f"LQR at {vx:g} m/s with q_vy {q_vy:g}, q_r {q_r:g}, r_mz {r_mz:g}"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", LinAlgWarning)  # ill-conditioned: no trusted P
            warnings.simplefilter("error", RuntimeWarning)  # overflow inside the solver
            p = solve_continuous_are(a_m, b_m, np.diag([q_vy, q_r]), np.array([[r_mz]]))
    except (np.linalg.LinAlgError, ValueError, LinAlgWarning, RuntimeWarning) as exc:
        raise GainDesignError(f"{where}: no Riccati solution ({exc}); scale the weights") from None
    k = (b_m.T @ p) / r_mz
    k0, k1 = float(k[0, 0]), float(k[0, 1])
    poles = np.linalg.eigvals(a_m - b_m @ k) if math.isfinite(k0) and math.isfinite(k1) else None
    if poles is None or not all(math.isfinite(z.real) and z.real < 0.0 for z in poles):
        raise GainDesignError(
            f"{where}: K = [{k0:g}, {k1:g}] does not stabilise the design model; scale the weights"
        )
    return k0, k1


def design_model(vehicle: NominalVehicle, controller: Controller) -> Bicycle:
    """The bicycle at the friction limit the LQR is designed on (see the module docstring)."""
    model = Bicycle.nominal(vehicle, controller.cornering_stiffness_scale)
    return dataclasses.replace(model, cr=model.cr * controller.limit_rear_stiffness_scale)


@dataclass(frozen=True)
class GainSchedule:
    """K tabled over speed; :meth:`gain` interpolates (and holds the ends)."""

    speeds_mps: tuple[float, ...]
    gains: tuple[tuple[float, float], ...]

    @classmethod
    def build(cls, vehicle: NominalVehicle, controller: Controller) -> GainSchedule:
        """The table for this vehicle and controller calibration (solved once per process and
        remembered: a campaign builds many ECUs from one calibration)."""
        return _build(vehicle, controller)

    def gain(self, vx: float) -> tuple[float, float]:
        """K at ``vx`` (m/s) by linear interpolation; the end values outside the table."""
        speeds = self.speeds_mps
        if vx <= speeds[0]:
            return self.gains[0]
        if vx >= speeds[-1]:
            return self.gains[-1]
        i = bisect.bisect_right(speeds, vx)
        v0, v1 = speeds[i - 1], speeds[i]
        w = (vx - v0) / (v1 - v0)
        (k00, k01), (k10, k11) = self.gains[i - 1], self.gains[i]
        return k00 + w * (k10 - k00), k01 + w * (k11 - k01)


@functools.lru_cache(maxsize=32)
def _build(vehicle: NominalVehicle, controller: Controller) -> GainSchedule:
    model = design_model(vehicle, controller)
    lo, hi, step = (
        controller.schedule_min_speed_mps,
        controller.schedule_max_speed_mps,
        controller.schedule_step_mps,
    )
    n = round((hi - lo) / step)
    speeds = [lo + i * step for i in range(n + 1)]
    if speeds[-1] < hi - 1e-9:
        speeds.append(hi)
    gains = tuple(
        lqr_gain(model, v, controller.q_vy, controller.q_r, controller.r_mz) for v in speeds
    )
    return GainSchedule(tuple(speeds), gains)
