"""The 2-DOF bicycle models at constant speed: ``linear`` and ``bilinear`` axle tires.

States vy, r (and the world pose X, Y, ψ); inputs δ and a yaw moment Mz. Brake pressures are
turned into the yaw moment they would make (no friction limit, speed unchanged): the 2-DOF
models are for analysis and for checking the four-wheel model, not for braking physics.
Integration: classical RK4 on (vy, r, ψ, X, Y).
"""

from __future__ import annotations

import math

from espsim.plant.models.state import Inputs, VehicleState
from espsim.plant.models.tires import bilinear_lateral
from espsim.plant.vehicle import Vehicle

Matrix2 = tuple[tuple[float, float], tuple[float, float]]


def bicycle_matrices(
    mass: float, iz: float, a: float, b: float, cf: float, cr: float, vx: float
) -> tuple[Matrix2, tuple[float, float], tuple[float, float]]:
    """Linear bicycle state space at speed ``vx`` (m/s): A, B_δ, B_M for x = [vy, r]."""
    a11 = -(cf + cr) / (mass * vx)
    a12 = -vx - (a * cf - b * cr) / (mass * vx)
    a21 = -(a * cf - b * cr) / (iz * vx)
    a22 = -(a * a * cf + b * b * cr) / (iz * vx)
    return ((a11, a12), (a21, a22)), (cf / mass, a * cf / iz), (0.0, 1.0 / iz)


class LinearBicycle:
    """Linear tires: Fy = Cα·α on each axle."""

    name = "linear"

    def __init__(self, vehicle: Vehicle) -> None:
        body, tires, brakes = vehicle.body, vehicle.tires, vehicle.brakes
        self.vehicle = vehicle
        self.mass = body.mass_kg
        self.iz = body.yaw_inertia_kgm2
        self.a = body.cg_to_front_axle_m
        self.b = body.cg_to_rear_axle_m
        self.cf = tires.front_axle_cornering_stiffness_n_per_rad
        self.cr = tires.rear_axle_cornering_stiffness_n_per_rad
        self.alpha_sat = math.radians(tires.saturation_slip_angle_deg)
        self.half_track = body.track_width_m / 2.0
        self.radius = body.wheel_radius_m
        gf = brakes.front_torque_gain_nm_per_bar
        gr = brakes.rear_torque_gain_nm_per_bar
        # yaw moment per bar at each wheel: y_i · gain / R (left wheels at +t/2)
        k = self.half_track / self.radius
        self._mz_per_bar = (k * gf, -k * gf, k * gr, -k * gr)

    # -- tires -----------------------------------------------------------------------------
    def axle_forces(self, alpha_f: float, alpha_r: float) -> tuple[float, float]:
        """Front and rear axle lateral forces, N."""
        return self.cf * alpha_f, self.cr * alpha_r

    def slip_angles(self, vx: float, vy: float, r: float, delta: float) -> tuple[float, float]:
        """αf = δ − (vy + a·r)/vx, αr = −(vy − b·r)/vx, rad."""
        return delta - (vy + self.a * r) / vx, -(vy - self.b * r) / vx

    def derivatives(
        self, vx: float, vy: float, r: float, delta: float, mz: float
    ) -> tuple[float, float, float]:
        """(v̇y, ṙ, ay) with ay = v̇y + vx·r, the body-frame lateral acceleration."""
        alpha_f, alpha_r = self.slip_angles(vx, vy, r, delta)
        fyf, fyr = self.axle_forces(alpha_f, alpha_r)
        ay = (fyf + fyr) / self.mass
        return ay - vx * r, (self.a * fyf - self.b * fyr + mz) / self.iz, ay

    # -- model interface -------------------------------------------------------------------
    def initial_state(self, speed_mps: float) -> VehicleState:
        w = speed_mps / self.radius
        return VehicleState(speed_mps, 0.0, 0.0, 0.0, 0.0, 0.0, (w, w, w, w))

    def brake_yaw_moment(self, brake_bar: tuple[float, float, float, float]) -> float:
        """Yaw moment the wheel pressures would make without any friction limit, N·m."""
        k = self._mz_per_bar
        return k[0] * brake_bar[0] + k[1] * brake_bar[1] + k[2] * brake_bar[2] + k[3] * brake_bar[3]

    def step(self, s: VehicleState, u: Inputs, dt: float) -> VehicleState:
        """Advance by ``dt`` seconds with RK4 (speed vx constant)."""
        vx, delta = s.vx, u.steer_rad
        mz = u.yaw_moment_nm + self.brake_yaw_moment(u.brake_bar)
        f = self.derivatives

        def rates(vy: float, r: float, psi: float) -> tuple[float, float, float, float, float]:
            dvy, dr, _ = f(vx, vy, r, delta, mz)
            c, sn = math.cos(psi), math.sin(psi)
            return dvy, dr, r, vx * c - vy * sn, vx * sn + vy * c

        vy, r, psi = s.vy, s.r, s.psi
        k1 = rates(vy, r, psi)
        h = dt / 2.0
        k2 = rates(vy + h * k1[0], r + h * k1[1], psi + h * k1[2])
        k3 = rates(vy + h * k2[0], r + h * k2[1], psi + h * k2[2])
        k4 = rates(vy + dt * k3[0], r + dt * k3[1], psi + dt * k3[2])
        w = dt / 6.0
        vy_n = vy + w * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        r_n = r + w * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        psi_n = psi + w * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        x_n = s.x + w * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3])
        y_n = s.y + w * (k1[4] + 2 * k2[4] + 2 * k3[4] + k4[4])
        _, _, ay = f(vx, vy_n, r_n, delta, mz)
        return VehicleState(
            vx, vy_n, r_n, x_n, y_n, psi_n, self._rolling(vx, vy_n, r_n, delta), -vy_n * r_n, ay
        )

    def _rolling(
        self, vx: float, vy: float, r: float, delta: float
    ) -> tuple[float, float, float, float]:
        """Free-rolling wheel spin from the wheel-centre velocity along each wheel, rad/s."""
        t, a, radius = self.half_track, self.a, self.radius
        c, sn = math.cos(delta), math.sin(delta)
        vyf = vy + a * r
        fl = ((vx - r * t) * c + vyf * sn) / radius
        fr = ((vx + r * t) * c + vyf * sn) / radius
        return fl, fr, (vx - r * t) / radius, (vx + r * t) / radius


class BilinearBicycle(LinearBicycle):
    """Bilinear axle tires: slope Cα up to αs, flat beyond, for both signs of slip."""

    name = "bilinear"

    def axle_forces(self, alpha_f: float, alpha_r: float) -> tuple[float, float]:
        s = self.alpha_sat
        return bilinear_lateral(alpha_f, self.cf, s), bilinear_lateral(alpha_r, self.cr, s)
