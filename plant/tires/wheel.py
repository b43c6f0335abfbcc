"""One wheel's Magic Formula tire for the per-step models: constants precomputed, one call.

:class:`WheelTire` evaluates the same MF 5.2 equations as
:meth:`~espsim.plant.tires.magic_formula.MagicFormula.forces` (to rounding, at equal friction
scales) with every per-vehicle constant folded in at construction (and cos(atan x), sin(2 atan x) in
closed form), and also returns the slope
``dFx/dκ`` the wheel-spin integration needs. Plain floats, compiled with mypyc.

Road friction (the rule): ``μ_road`` is the peak friction coefficient at the file's nominal
load ``FNOMIN·LFZO`` in each direction, so the file's λμ are multiplied by
``μ_road / (PDX1·LMUX)`` for Fx and ``μ_road / (PDY1·LMUY)`` for Fy (a file fitted on a dry
test surface describes that tire on a road of friction μ_road). Load sensitivity (PDX2, PDY2)
still makes a lighter wheel grip a little more than μ_road·Fz.

A right-hand tire (``mirror``) has the file's lateral characteristic mirrored, as a tire
tool does for the other side of the car (``Fy_R(κ, α) = −Fy_L(κ, −α)``): ply-steer and conicity
then pull the two sides of an axle in opposite directions instead of steering the car.
"""

from __future__ import annotations

import math
from math import atan, cos, sin, sqrt

from espsim.plant.tires.magic_formula import EPS, MagicFormula


class WheelTire:
    """A tire of one side of the car: ``evaluate(κ, tan α, Fz, μ) -> (Fx, Fy, dFx/dκ)``."""

    def __init__(self, tire: MagicFormula, mirror: bool = False) -> None:
        p, q, s = tire.longitudinal, tire.lateral, tire.scaling
        self.mirror = mirror
        self.fz0 = tire.fz_nominal_n * s.lfzo
        self.inv_fz0 = 1.0 / self.fz0
        self.mu_ref_x = p.pdx1 * s.lmux
        """Peak μx at the nominal load on the file's test surface."""
        self.mu_ref_y = q.pdy1 * s.lmuy
        """Peak μy at the nominal load on the file's test surface."""
        # longitudinal, pure slip
        self.phx1, self.phx2 = p.phx1 * s.lhx, p.phx2 * s.lhx
        self.cx = p.pcx1 * s.lcx
        self.pdx1, self.pdx2 = p.pdx1 * s.lmux, p.pdx2 * s.lmux
        self.pex1, self.pex2, self.pex3, self.pex4 = p.pex1, p.pex2, p.pex3, p.pex4
        self.lex = s.lex
        self.pkx1, self.pkx2, self.pkx3 = p.pkx1 * s.lkx, p.pkx2 * s.lkx, p.pkx3
        self.pvx1, self.pvx2 = p.pvx1 * s.lvx * s.lmux, p.pvx2 * s.lvx * s.lmux
        # lateral, pure slip
        self.phy1, self.phy2 = q.phy1 * s.lhy, q.phy2 * s.lhy
        self.cy = q.pcy1 * s.lcy
        self.pdy1, self.pdy2 = q.pdy1 * s.lmuy, q.pdy2 * s.lmuy
        self.pey1, self.pey2, self.pey3 = q.pey1, q.pey2, q.pey3
        self.ley = s.ley
        self.ky_scale = q.pky1 * self.fz0 * s.lky
        self.inv_pky2_fz0 = 1.0 / (q.pky2 * self.fz0)
        self.pvy1, self.pvy2 = q.pvy1 * s.lvy * s.lmuy, q.pvy2 * s.lvy * s.lmuy
        # combined slip
        self.rbx1, self.rbx2, self.rcx1 = p.rbx1 * s.lxal, p.rbx2, p.rcx1
        self.rex1, self.rex2, self.rhx1 = p.rex1, p.rex2, p.rhx1
        self.rby1, self.rby2, self.rby3, self.rcy1 = q.rby1 * s.lyka, q.rby2, q.rby3, q.rcy1
        self.rey1, self.rey2, self.rhy1, self.rhy2 = q.rey1, q.rey2, q.rhy1, q.rhy2
        self.rvy1, self.rvy2, self.rvy4 = q.rvy1, q.rvy2, q.rvy4
        self.rvy5, self.rvy6, self.lvyka = q.rvy5, q.rvy6, s.lvyka

    def evaluate(
        self, kappa: float, tan_alpha: float, fz: float, mu: float
    ) -> tuple[float, float, float]:
        """(Fx, Fy, dFx/dκ) in N at slip ratio ``kappa``, lateral slip ``tan_alpha`` (ISO:
        vy/|vx| of the wheel centre) and load ``fz`` on a road of friction ``mu``."""
        return self.evaluate_scaled(kappa, tan_alpha, fz, mu / self.mu_ref_x, mu / self.mu_ref_y)

    def evaluate_scaled(
        self, kappa: float, tan_alpha: float, fz: float, scale_x: float, scale_y: float
    ) -> tuple[float, float, float]:
        """:meth:`evaluate` with the friction scales λμx, λμy given directly.

        ``dFx/dκ`` is the slope of the pure-slip curve weighted by side slip (the change of
        the weight itself is left out), never below 0: past the peak the wheel-spin
        integration treats the tire explicitly.
        """
        if fz <= 0.0:
            return 0.0, 0.0, 0.0
        if self.mirror:
            tan_alpha = -tan_alpha
        dfz = (fz - self.fz0) * self.inv_fz0
        # -- Fx0 --
        kx = kappa + self.phx1 + self.phx2 * dfz
        dx = (self.pdx1 + self.pdx2 * dfz) * scale_x * fz
        ex = (self.pex1 + self.pex2 * dfz + self.pex3 * dfz * dfz) * self.lex
        ex *= (1.0 - self.pex4) if kx >= 0.0 else (1.0 + self.pex4)
        if ex > 1.0:
            ex = 1.0
        cx = self.cx
        bx = fz * (self.pkx1 + self.pkx2 * dfz) * math.exp(self.pkx3 * dfz) / (cx * dx + EPS)
        bk = bx * kx
        phi = bk - ex * (bk - atan(bk))
        cphi = cx * atan(phi)
        fx0 = dx * sin(cphi) + fz * (self.pvx1 + self.pvx2 * dfz) * scale_x
        slope = dx * cos(cphi) * cx / (1.0 + phi * phi) * bx * (1.0 - ex + ex / (1.0 + bk * bk))
        # -- Fy0 --
        ay = tan_alpha + self.phy1 + self.phy2 * dfz
        muy = (self.pdy1 + self.pdy2 * dfz) * scale_y
        dy = muy * fz
        ey = (self.pey1 + self.pey2 * dfz) * self.ley
        ey *= (1.0 - self.pey3) if ay >= 0.0 else (1.0 + self.pey3)
        if ey > 1.0:
            ey = 1.0
        cy = self.cy
        z = fz * self.inv_pky2_fz0
        by = self.ky_scale * (2.0 * z / (1.0 + z * z)) / (cy * dy + EPS)  # sin(2 atan z)
        ba = by * ay
        fy0 = (
            dy * sin(cy * atan(ba - ey * (ba - atan(ba))))
            + fz * (self.pvy1 + self.pvy2 * dfz) * scale_y
        )
        # -- combined: Fx weighted by side slip --
        w = self.rbx2 * kappa
        bxa = self.rbx1 / sqrt(1.0 + w * w)  # cos(atan w)
        exa = self.rex1 + self.rex2 * dfz
        if exa > 1.0:
            exa = 1.0
        gxa = _curve(bxa, self.rcx1, exa, tan_alpha + self.rhx1) / _curve(
            bxa, self.rcx1, exa, self.rhx1
        )
        # -- combined: Fy weighted by longitudinal slip, plus the κ-induced side force --
        w = self.rby2 * (tan_alpha - self.rby3)
        byk = self.rby1 / sqrt(1.0 + w * w)
        eyk = self.rey1 + self.rey2 * dfz
        if eyk > 1.0:
            eyk = 1.0
        shyk = self.rhy1 + self.rhy2 * dfz
        gyk = _curve(byk, self.rcy1, eyk, kappa + shyk) / _curve(byk, self.rcy1, eyk, shyk)
        w = self.rvy4 * tan_alpha
        dvyk = dy * (self.rvy1 + self.rvy2 * dfz) / sqrt(1.0 + w * w)
        svyk = dvyk * sin(self.rvy5 * atan(self.rvy6 * kappa)) * self.lvyka
        fy = gyk * fy0 + svyk
        dfx = gxa * slope
        if dfx < 0.0:
            dfx = 0.0
        if self.mirror:
            fy = -fy
        return gxa * fx0, fy, dfx


def _curve(b: float, c: float, e: float, x: float) -> float:
    """cos(C atan(B·x − E(B·x − atan B·x))): the combined-slip weighting curve."""
    bx = b * x
    return cos(c * atan(bx - e * (bx - atan(bx))))
