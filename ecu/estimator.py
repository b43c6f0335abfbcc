"""State estimators on [vy, r]: a linear Kalman filter (filterpy's equations), or filterpy's UKF
with saturating tires.

Each cycle the model is rebuilt at the current speed and discretised (zero-order hold).
Inputs are δ and the yaw moment the brakes actually produce (from the *measured* pressures).
Measurements are the gyro's yaw rate and the lateral acceleration (ay = v̇y + vx·r); either may
be missing (None) for a cycle, then only the prediction runs.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple, Protocol

import numpy as np

from espsim.dbc.units import GRAVITY
from espsim.ecu.calibration import Estimator as EstimatorCal
from espsim.ecu.calibration import NominalVehicle
from espsim.ecu.kalman import Kalman2
from espsim.ecu.model import Bicycle, discretise

if TYPE_CHECKING:  # filterpy (with scipy.stats) is imported only by the filters that use it
    from filterpy.kalman import KalmanFilter
MIN_SPEED = 3.0
"""m/s: below this the bicycle model is not used (the state is held at zero slip)."""


class Estimate(NamedTuple):
    vy: float
    """m/s"""
    r: float
    """rad/s"""
    beta: float
    """side-slip angle atan(vy / vx), rad"""
    nis: float
    """normalised innovation squared of the last update (0 when none): ~χ²(dim z)"""
    yaw_innovation: float
    """measured − predicted yaw rate of the last update, rad/s"""


class StateEstimator(Protocol):
    def reset(self, vy: float, r: float) -> None: ...

    def step(
        self,
        dt: float,
        vx: float,
        delta: float,
        mz_brake: float,
        yaw_rate: float | None,
        ay: float | None,
        mu: float,
    ) -> Estimate: ...


class LinearKalman:
    """Linear Kalman filter on the bicycle, re-discretised every cycle.

    ``backend="floats"`` (default) runs filterpy's equations in plain floats
    (:class:`ecu.kalman.Kalman2`, ≈ 2 µs a cycle); ``"filterpy"`` runs filterpy's
    ``KalmanFilter`` itself (≈ 36 µs). Both give the same estimates (tested).
    """

    def __init__(self, vehicle: NominalVehicle, cal: EstimatorCal, backend: str = "floats") -> None:
        if backend not in ("floats", "filterpy"):
            raise ValueError(
                f"Kalman filter backend must be 'floats' or 'filterpy', not {backend!r}"
            )
        self.model = Bicycle.nominal(vehicle, cal.cornering_stiffness_scale)
        self.cal = cal
        self.backend = backend
        p0 = self._p0 = ((cal.initial_variance_vy, 0.0), (0.0, cal.initial_variance_r))
        self._var_yaw = cal.yaw_rate_noise_rad_s**2
        self._var_ay = cal.lat_accel_noise_m_s2**2
        self.filter: Kalman2 | None = None
        """The plain-float filter (backend ``floats``)."""
        self.kf: KalmanFilter | None = None
        """filterpy's filter (backend ``filterpy``)."""
        if backend == "floats":
            self.filter = Kalman2((0.0, 0.0), p0)
        else:
            from filterpy.kalman import KalmanFilter

            kf = KalmanFilter(dim_x=2, dim_z=2, dim_u=2)
            kf.x = np.zeros((2, 1))
            kf.P = np.array(p0)
            kf.F = np.eye(2)
            kf.B = np.zeros((2, 2))
            kf.Q = np.zeros((2, 2))
            self._u = np.zeros((2, 1))
            self.kf = kf
            self._r_full = np.diag([self._var_yaw, self._var_ay])
            self._r_yaw = np.array([[self._var_yaw]])
            self._r_ay = np.array([[self._var_ay]])

    def reset(self, vy: float, r: float) -> None:
        """Restart from state (vy, r) with the initial covariance."""
        if self.kf is not None:
            self.kf.x = np.array(((vy,), (r,)))
            self.kf.P = np.array(self._p0)
        else:
            self.filter = Kalman2((vy, r), self._p0)

    def step(
        self,
        dt: float,
        vx: float,
        delta: float,
        mz_brake: float,
        yaw_rate: float | None,
        ay: float | None,
        mu: float,
    ) -> Estimate:
        if vx < MIN_SPEED:
            r = yaw_rate if yaw_rate is not None else 0.0
            if self.kf is not None:
                self.kf.x[0, 0], self.kf.x[1, 0] = 0.0, r
            elif self.filter is not None:
                self.filter.x = (0.0, r)
            return Estimate(0.0, r, 0.0, 0.0, 0.0)
        a, b_delta, b_mz = self.model.matrices(vx)
        f, (g_delta, g_mz) = discretise(a, (b_delta, b_mz), dt)
        q = (self.cal.process_noise_vy * dt, self.cal.process_noise_r * dt)
        row = self.model.lateral_acceleration_row(vx)
        if self.kf is not None:
            return self._step_filterpy(vx, delta, mz_brake, yaw_rate, ay, f, g_delta, g_mz, q, row)
        kf = self.filter
        assert kf is not None
        c_vy, c_r, d_delta = row
        kf.predict(
            f,
            (g_delta[0] * delta + g_mz[0] * mz_brake, g_delta[1] * delta + g_mz[1] * mz_brake),
            q,
        )
        nis = innovation = 0.0
        if yaw_rate is not None and ay is not None:
            kf.update2(
                (yaw_rate, ay - d_delta * delta),
                ((0.0, 1.0), (c_vy, c_r)),
                (self._var_yaw, self._var_ay),
            )
        elif yaw_rate is not None:
            kf.update1(yaw_rate, (0.0, 1.0), self._var_yaw)
        elif ay is not None:
            kf.update1(ay - d_delta * delta, (c_vy, c_r), self._var_ay)
        if yaw_rate is not None or ay is not None:
            nis = kf.nis
            innovation = kf.y[0] if yaw_rate is not None else 0.0
        vy, r = kf.x
        return Estimate(vy, r, math.atan2(vy, vx), nis, innovation)

    def _step_filterpy(
        self,
        vx: float,
        delta: float,
        mz_brake: float,
        yaw_rate: float | None,
        ay: float | None,
        f: tuple[tuple[float, float], tuple[float, float]],
        g_delta: tuple[float, float],
        g_mz: tuple[float, float],
        q: tuple[float, float],
        row: tuple[float, float, float],
    ) -> Estimate:
        """The same cycle run by filterpy's ``KalmanFilter``; ``row`` is (c_vy, c_r, d_δ)."""
        kf = self.kf
        assert kf is not None
        (f1, f2) = f
        big_f, big_b, big_q, u = kf.F, kf.B, kf.Q, self._u  # filled in place: no new arrays
        big_f[0, 0], big_f[0, 1], big_f[1, 0], big_f[1, 1] = f1[0], f1[1], f2[0], f2[1]
        big_b[0, 0], big_b[0, 1] = g_delta[0], g_mz[0]
        big_b[1, 0], big_b[1, 1] = g_delta[1], g_mz[1]
        big_q[0, 0], big_q[1, 1] = q
        u[0, 0], u[1, 0] = delta, mz_brake
        kf.predict(u=u)
        nis = innovation = 0.0
        c_vy, c_r, d_delta = row
        if yaw_rate is not None and ay is not None:
            z = np.array(((yaw_rate,), (ay - d_delta * delta,)))
            kf.update(z, R=self._r_full, H=np.array(((0.0, 1.0), (c_vy, c_r))))
        elif yaw_rate is not None:
            kf.update(np.array(((yaw_rate,),)), R=self._r_yaw, H=np.array(((0.0, 1.0),)))
        elif ay is not None:
            z = np.array(((ay - d_delta * delta,),))
            kf.update(z, R=self._r_ay, H=np.array(((c_vy, c_r),)))
        if yaw_rate is not None or ay is not None:
            y, s = kf.y, kf.S
            nis = float((y.T @ np.linalg.solve(s, y))[0, 0])
            innovation = float(y[0, 0]) if yaw_rate is not None else 0.0
        vy, r = float(kf.x[0, 0]), float(kf.x[1, 0])
        return Estimate(vy, r, math.atan2(vy, vx), nis, innovation)


class SaturatingUkf:
    """filterpy ``UnscentedKalmanFilter`` on a bicycle whose axle forces saturate at μ·Fz.

    Axle force Fy = Fmax·tanh(Cα·α / Fmax) with Fmax = μ·m·g·(share of the axle): linear for
    small slip, flat at the friction limit, smooth for the sigma points.
    """

    def __init__(self, vehicle: NominalVehicle, cal: EstimatorCal) -> None:
        self.model = Bicycle.nominal(vehicle, cal.cornering_stiffness_scale)
        self.cal = cal
        length = vehicle.wheelbase_m
        self._fz_front = vehicle.mass_kg * GRAVITY * vehicle.cg_to_rear_axle_m / length
        self._fz_rear = vehicle.mass_kg * GRAVITY * vehicle.cg_to_front_axle_m / length
        from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

        points = MerweScaledSigmaPoints(2, alpha=0.3, beta=2.0, kappa=0.0)
        ukf = UnscentedKalmanFilter(
            dim_x=2, dim_z=2, dt=0.01, hx=self._hx, fx=self._fx, points=points
        )
        ukf.x = np.zeros(2)
        ukf.P = np.diag([cal.initial_variance_vy, cal.initial_variance_r])
        self.ukf = ukf
        self._r_full = np.diag([cal.yaw_rate_noise_rad_s**2, cal.lat_accel_noise_m_s2**2])

    def reset(self, vy: float, r: float) -> None:
        """Restart from state (vy, r) with the initial covariance."""
        self.ukf.x = np.array((vy, r))
        self.ukf.P = np.diag([self.cal.initial_variance_vy, self.cal.initial_variance_r])

    def _forces(
        self, vx: float, vy: float, r: float, delta: float, mu: float
    ) -> tuple[float, float]:
        m = self.model
        af = delta - (vy + m.a * r) / vx
        ar = -(vy - m.b * r) / vx
        ff = mu * self._fz_front
        fr = mu * self._fz_rear
        return ff * math.tanh(m.cf * af / ff), fr * math.tanh(m.cr * ar / fr)

    def _fx(
        self,
        x: np.ndarray,
        dt: float,
        vx: float = 20.0,
        delta: float = 0.0,
        mz: float = 0.0,
        mu: float = 1.0,
    ) -> np.ndarray:
        m = self.model
        vy, r = float(x[0]), float(x[1])
        steps = 2
        h = dt / steps
        for _ in range(steps):  # two semi-implicit Euler sub-steps
            fyf, fyr = self._forces(vx, vy, r, delta, mu)
            vy += h * ((fyf + fyr) / m.mass - vx * r)
            r += h * ((m.a * fyf - m.b * fyr + mz) / m.iz)
        return np.array((vy, r))

    def _hx(
        self, x: np.ndarray, vx: float = 20.0, delta: float = 0.0, mu: float = 1.0
    ) -> np.ndarray:
        fyf, fyr = self._forces(vx, float(x[0]), float(x[1]), delta, mu)
        return np.array((float(x[1]), (fyf + fyr) / self.model.mass))

    def step(
        self,
        dt: float,
        vx: float,
        delta: float,
        mz_brake: float,
        yaw_rate: float | None,
        ay: float | None,
        mu: float,
    ) -> Estimate:
        ukf = self.ukf
        if vx < MIN_SPEED:
            ukf.x = np.array((0.0, yaw_rate if yaw_rate is not None else 0.0))
            return Estimate(0.0, float(ukf.x[1]), 0.0, 0.0, 0.0)
        ukf.Q = np.diag((self.cal.process_noise_vy * dt, self.cal.process_noise_r * dt))
        ukf.predict(dt=dt, vx=vx, delta=delta, mz=mz_brake, mu=mu)
        nis = innovation = 0.0
        if yaw_rate is not None and ay is not None:
            ukf.update(np.array((yaw_rate, ay)), R=self._r_full, vx=vx, delta=delta, mu=mu)
            y, s = ukf.y, ukf.S
            nis = float(y @ np.linalg.solve(s, y))
            innovation = float(y[0])
        vy, r = float(ukf.x[0]), float(ukf.x[1])
        return Estimate(vy, r, math.atan2(vy, vx), nis, innovation)


def make_estimator(vehicle: NominalVehicle, cal: EstimatorCal) -> StateEstimator:
    """The estimator the calibration asks for (``kf`` or ``ukf``)."""
    if cal.kind == "ukf":
        return SaturatingUkf(vehicle, cal)
    return LinearKalman(vehicle, cal, backend="filterpy" if cal.kind == "kf-filterpy" else "floats")
