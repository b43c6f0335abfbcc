"""A two-state linear Kalman filter in plain floats: filterpy's ``KalmanFilter`` equations.

Per ECU cycle, filterpy's ``predict`` + ``update`` on 2×2 numpy arrays cost ≈ 36 µs here, the
same algebra on floats ≈ 2 µs. The equations are filterpy's, term for term
(``filterpy/kalman/kalman_filter.py``): prediction x⁻ = F·x + B·u, P⁻ = F·P·Fᵀ + Q; update with
y = z − H·x⁻, S = H·P⁻·Hᵀ + R, K = P⁻·Hᵀ·S⁻¹, x = x⁻ + K·y and the Joseph form
P = (I − K·H)·P⁻·(I − K·H)ᵀ + K·R·Kᵀ. The tests run both on the same inputs and compare.
The attribute names follow filterpy (``x``, ``P``, ``x_prior``, ``P_prior``, ``y``, ``S``).
"""

from __future__ import annotations

Vec2 = tuple[float, float]
Mat2 = tuple[Vec2, Vec2]


class Kalman2:
    """Linear Kalman filter on a 2-vector with one or two measurements per update."""

    __slots__ = ("P", "P_prior", "S", "nis", "x", "x_prior", "y")

    def __init__(self, x: Vec2, p: Mat2) -> None:
        self.x: Vec2 = x
        """state estimate"""
        self.P: Mat2 = p
        """state covariance"""
        self.x_prior: Vec2 = x
        self.P_prior: Mat2 = p
        self.y: tuple[float, ...] = ()
        """innovation of the last update (length = measurements)"""
        self.S: tuple[tuple[float, ...], ...] = ()
        """innovation covariance of the last update"""
        self.nis = 0.0
        """normalised innovation squared yᵀ·S⁻¹·y of the last update"""

    def predict(self, f: Mat2, bu: Vec2, q: Vec2) -> None:
        """x = F·x + B·u (``bu`` is B·u, multiplied out), P = F·P·Fᵀ + diag(``q``); F is ``f``."""
        (f11, f12), (f21, f22) = f
        x1, x2 = self.x
        (p11, p12), (p21, p22) = self.P
        a11 = f11 * p11 + f12 * p21  # F·P
        a12 = f11 * p12 + f12 * p22
        a21 = f21 * p11 + f22 * p21
        a22 = f21 * p12 + f22 * p22
        self.x = (f11 * x1 + f12 * x2 + bu[0], f21 * x1 + f22 * x2 + bu[1])
        self.P = (
            (a11 * f11 + a12 * f12 + q[0], a11 * f21 + a12 * f22),
            (a21 * f11 + a22 * f12, a21 * f21 + a22 * f22 + q[1]),
        )
        self.x_prior, self.P_prior = self.x, self.P

    def update1(self, z: float, h: Vec2, r: float) -> None:
        """Update with one measurement z = h·x + noise of variance ``r``."""
        h1, h2 = h
        x1, x2 = self.x
        (p11, p12), (p21, p22) = self.P
        y = z - (h1 * x1 + h2 * x2)
        c1 = p11 * h1 + p12 * h2  # P·hᵀ
        c2 = p21 * h1 + p22 * h2
        s = h1 * c1 + h2 * c2 + r
        k1, k2 = c1 / s, c2 / s
        self.x = (x1 + k1 * y, x2 + k2 * y)
        # Joseph form with I − K·h = [[1 − k1 h1, −k1 h2], [−k2 h1, 1 − k2 h2]]
        i11, i12, i21, i22 = 1.0 - k1 * h1, -k1 * h2, -k2 * h1, 1.0 - k2 * h2
        self.P = _joseph(
            i11, i12, i21, i22, p11, p12, p21, p22, k1 * k1 * r, k1 * k2 * r, k2 * k2 * r
        )
        self.y, self.S, self.nis = (y,), ((s,),), y * y / s

    def update2(self, z: Vec2, h: Mat2, r: Vec2) -> None:
        """Update with two measurements z = h·x + noise of variances diag(``r``)."""
        (h11, h12), (h21, h22) = h
        r1, r2 = r
        x1, x2 = self.x
        (p11, p12), (p21, p22) = self.P
        y1 = z[0] - (h11 * x1 + h12 * x2)
        y2 = z[1] - (h21 * x1 + h22 * x2)
        c11 = p11 * h11 + p12 * h12  # P·Hᵀ
        c12 = p11 * h21 + p12 * h22
        c21 = p21 * h11 + p22 * h12
        c22 = p21 * h21 + p22 * h22
        s11 = h11 * c11 + h12 * c21 + r1  # H·P·Hᵀ + R
        s12 = h11 * c12 + h12 * c22
        s21 = h21 * c11 + h22 * c21
        s22 = h21 * c12 + h22 * c22 + r2
        det = s11 * s22 - s12 * s21
        t11, t12, t21, t22 = s22 / det, -s12 / det, -s21 / det, s11 / det  # S⁻¹
        k11 = c11 * t11 + c12 * t21  # K = P·Hᵀ·S⁻¹
        k12 = c11 * t12 + c12 * t22
        k21 = c21 * t11 + c22 * t21
        k22 = c21 * t12 + c22 * t22
        self.x = (x1 + k11 * y1 + k12 * y2, x2 + k21 * y1 + k22 * y2)
        i11 = 1.0 - (k11 * h11 + k12 * h21)
        i12 = -(k11 * h12 + k12 * h22)
        i21 = -(k21 * h11 + k22 * h21)
        i22 = 1.0 - (k21 * h12 + k22 * h22)
        krk11 = k11 * k11 * r1 + k12 * k12 * r2  # K·R·Kᵀ (R diagonal)
        krk12 = k11 * k21 * r1 + k12 * k22 * r2
        krk22 = k21 * k21 * r1 + k22 * k22 * r2
        self.P = _joseph(i11, i12, i21, i22, p11, p12, p21, p22, krk11, krk12, krk22)
        self.y, self.S = (y1, y2), ((s11, s12), (s21, s22))
        self.nis = y1 * (t11 * y1 + t12 * y2) + y2 * (t21 * y1 + t22 * y2)


def _joseph(
    i11: float,
    i12: float,
    i21: float,
    i22: float,
    p11: float,
    p12: float,
    p21: float,
    p22: float,
    krk11: float,
    krk12: float,
    krk22: float,
) -> Mat2:
    """(I − K·H)·P·(I − K·H)ᵀ + K·R·Kᵀ from the elements of I − K·H, P and K·R·Kᵀ."""
    a11 = i11 * p11 + i12 * p21
    a12 = i11 * p12 + i12 * p22
    a21 = i21 * p11 + i22 * p21
    a22 = i21 * p12 + i22 * p22
    return (
        (a11 * i11 + a12 * i12 + krk11, a11 * i21 + a12 * i22 + krk12),
        (a21 * i11 + a22 * i12 + krk12, a21 * i21 + a22 * i22 + krk22),
    )
