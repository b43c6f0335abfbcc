"""The ECU's nominal bicycle model in plain floats (2×2 algebra is faster without numpy).

State x = [vy, r] (m/s, rad/s); inputs δ (road-wheel angle, rad) and Mz (N·m).
"""

from __future__ import annotations

from dataclasses import dataclass

from espsim.ecu.calibration import NominalVehicle

Vec2 = tuple[float, float]
Mat2 = tuple[Vec2, Vec2]


@dataclass(frozen=True, slots=True)
class Bicycle:
    """Linear bicycle with axle cornering stiffnesses ``cf``, ``cr`` (N/rad)."""

    mass: float
    iz: float
    a: float
    b: float
    cf: float
    cr: float

    @classmethod
    def nominal(cls, vehicle: NominalVehicle, stiffness_scale: float = 1.0) -> Bicycle:
        return cls(
            vehicle.mass_kg,
            vehicle.yaw_inertia_kgm2,
            vehicle.cg_to_front_axle_m,
            vehicle.cg_to_rear_axle_m,
            vehicle.front_axle_cornering_stiffness_n_per_rad * stiffness_scale,
            vehicle.rear_axle_cornering_stiffness_n_per_rad * stiffness_scale,
        )

    @property
    def understeer_gradient(self) -> float:
        """Kus = m (b Cr − a Cf) / (L Cf Cr), rad per m/s²."""
        return (
            self.mass
            * (self.b * self.cr - self.a * self.cf)
            / ((self.a + self.b) * self.cf * self.cr)
        )

    def matrices(self, vx: float) -> tuple[Mat2, Vec2, Vec2]:
        """A, B_δ, B_M at speed ``vx`` (m/s)."""
        m, iz, a, b, cf, cr = self.mass, self.iz, self.a, self.b, self.cf, self.cr
        a11 = -(cf + cr) / (m * vx)
        a12 = -vx - (a * cf - b * cr) / (m * vx)
        a21 = -(a * cf - b * cr) / (iz * vx)
        a22 = -(a * a * cf + b * b * cr) / (iz * vx)
        return ((a11, a12), (a21, a22)), (cf / m, a * cf / iz), (0.0, 1.0 / iz)

    def lateral_acceleration_row(self, vx: float) -> tuple[float, float, float]:
        """(c_vy, c_r, d_δ) with ay = c_vy·vy + c_r·r + d_δ·δ  (ay = v̇y + vx·r)."""
        (row, _), b_delta, _ = self.matrices(vx)
        return row[0], row[1] + vx, b_delta[0]

    def steady_state(self, vx: float, delta: float, r: float) -> tuple[float, float]:
        """(vy, Mz) that hold yaw rate ``r`` at ``delta`` in steady state (v̇y = ṙ = 0)."""
        (row1, row2), (b1, b2), _ = self.matrices(vx)
        vy = -(row1[1] * r + b1 * delta) / row1[0]
        mz = -self.iz * (row2[0] * vy + row2[1] * r + b2 * delta)
        return vy, mz


SERIES_ORDER = 5


def discretise(a: Mat2, b: tuple[Vec2, ...], dt: float) -> tuple[Mat2, tuple[Vec2, ...]]:
    """Zero-order hold: F = e^{A dt} and G = (∫₀^dt e^{A s} ds)·B, by a 5th-order series.

    F = Σ (A dt)^k / k!,  Γ = dt · Σ (A dt)^k / (k+1)!,  k = 0..5. At dt = 10 ms and every speed
    the ESP works at (‖A dt‖ < 0.4) the error is below 1e-4 of ``scipy.linalg.expm`` (tested).
    """
    (a11, a12), (a21, a22) = a
    m11, m12, m21, m22 = a11 * dt, a12 * dt, a21 * dt, a22 * dt
    # running power P = (A dt)^k / k!, sums for F and for Γ/dt
    p11, p12, p21, p22 = 1.0, 0.0, 0.0, 1.0
    f11, f12, f21, f22 = 1.0, 0.0, 0.0, 1.0
    g11, g12, g21, g22 = 1.0, 0.0, 0.0, 1.0
    for k in range(1, SERIES_ORDER + 1):
        p11, p12, p21, p22 = (
            (p11 * m11 + p12 * m21) / k,
            (p11 * m12 + p12 * m22) / k,
            (p21 * m11 + p22 * m21) / k,
            (p21 * m12 + p22 * m22) / k,
        )
        f11, f12, f21, f22 = f11 + p11, f12 + p12, f21 + p21, f22 + p22
        c = 1.0 / (k + 1)
        g11, g12, g21, g22 = g11 + p11 * c, g12 + p12 * c, g21 + p21 * c, g22 + p22 * c
    g11, g12, g21, g22 = g11 * dt, g12 * dt, g21 * dt, g22 * dt
    gs = tuple((g11 * v[0] + g12 * v[1], g21 * v[0] + g22 * v[1]) for v in b)
    return ((f11, f12), (f21, f22)), gs
