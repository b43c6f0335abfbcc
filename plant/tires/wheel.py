"""One wheel's Magic Formula tire for the per-step models: constants precomputed, one call.

:class:`WheelTire` evaluates the same MF 5.2 equations as
:meth:`~espsim.plant.tires.magic_formula.MagicFormula.forces` (to rounding, at equal friction
scales) with every per-vehicle constant folded in at construction (and cos(atan x), sin(2 atan x) in
closed form), and also returns the slope
``dFx/dκ`` the wheel-spin integration needs. Plain floats, compiled with mypyc.

Road friction (the rule): ``μ_road`` is the peak friction coefficient in each direction at the
reference load (``reference_load_n``: the vehicle's mean static wheel load m·g/4; the file's
nominal load ``FNOMIN·LFZO`` when not given), so the file's λμ are multiplied by
``μ_road / μ_file(reference load)`` (μ_file = (PDX1 + PDX2·dfz)·LMUX, the same with PDY for Fy):
a file fitted on a dry test surface describes that tire on a road of friction μ_road. Load
sensitivity (PDX2, PDY2) still makes a lighter wheel grip a little more than μ_road·Fz and a
heavier one a little less.

Spinning wheels (espsim's addition): beyond |κ| = 1 (driving: the wheel's circumference runs
more than twice the car's speed) the force is that of |κ| = 1, the sliding friction; the
file's curve, extrapolated, would fall to sin(C·π/2) of its peak (0.25 for PCX1 1.84) and let a
spinning wheel run away.

Sliding direction (espsim's addition to MF 5.2): the combined-slip weighting functions do not
keep a sliding tire's force collinear with its sliding velocity (a locked wheel of the packaged
file pulls up to 10° off it). From a total slip σ = √(κ² + tan²α) of ``SLIDE_FROM`` on, the
force's direction is turned towards (κ, −tan α), the direction against the contact patch's
sliding velocity, fully from ``SLIDE_FULL`` (a locked wheel, κ = −1) with a smoothstep in
between; its magnitude stays the Magic Formula's. Below ``SLIDE_FROM`` (the whole range of
normal driving and the peak) the forces are MF 5.2 unchanged.

Friction ellipse (espsim's addition): under combined slip the file's weighting functions can
leave both forces near their peaks at once (the packaged file at κ −0.095 and α 7.3°, both
near their peaks: 1.30·μ·Fz), so the combined force is limited to the ellipse of the pure-slip
peaks at this load, (Fx/Dx')² + (Fy/Dy')² ≤ 1 with D' = D + |S_V| (the peak plus the curve's
vertical shift), by scaling both components (its direction kept): fully where both forces are
a substantial share of their peaks (``COMBINED_FULL``), not at all near pure slip
(``COMBINED_FROM``: the pure-slip curves are MF 5.2's exactly), a smoothstep in between.

A right-hand tire (``mirror``) has the file's lateral characteristic mirrored, as a tire
tool does for the other side of the car (``Fy_R(κ, α) = −Fy_L(κ, −α)``): ply-steer and conicity
then pull the two sides of an axle in opposite directions instead of steering the car.
"""

from __future__ import annotations

import math
from math import atan, cos, sin, sqrt

from espsim.dbc.units import GRAVITY
from espsim.plant.tires.magic_formula import EPS, MagicFormula

SLIDE_FROM = 0.3
"""Total slip from which a tire's force turns towards its sliding direction."""
COMBINED_FROM = 0.05
"""The friction-ellipse limit acts once the smaller force is this share of its peak (below it,
pure slip with the curves' own shifts: MF 5.2 exactly) ..."""
COMBINED_FULL = 0.3
"""... and fully from this share on (a smoothstep in between)."""
SLIDE_FULL = 1.0
"""Total slip from which the force points exactly against the sliding velocity."""


def reference_load_n(mass_kg: float) -> float:
    """The load at which the road's μ is a car's tire peak: its mean static wheel load, m·g/4."""
    return mass_kg * GRAVITY / 4.0


class WheelTire:
    """A tire of one side of the car: ``evaluate(κ, tan α, Fz, μ) -> (Fx, Fy, dFx/dκ)``."""

    def __init__(
        self, tire: MagicFormula, mirror: bool = False, reference_load_n: float | None = None
    ) -> None:
        p, q, s = tire.longitudinal, tire.lateral, tire.scaling
        self.mirror = mirror
        self.fz0 = tire.fz_nominal_n * s.lfzo
        self.inv_fz0 = 1.0 / self.fz0
        self.fz_ref = self.fz0 if reference_load_n is None else reference_load_n
        """The load at which the road's μ is the tire's peak friction, N."""
        dfz_ref = (self.fz_ref - self.fz0) * self.inv_fz0
        self.mu_ref_x = (p.pdx1 + p.pdx2 * dfz_ref) * s.lmux
        """Peak μx at the reference load on the file's test surface."""
        self.mu_ref_y = (q.pdy1 + q.pdy2 * dfz_ref) * s.lmuy
        """Peak μy at the reference load on the file's test surface."""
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
        self.kappa_side = q.rvy6 != 0.0 and (q.rvy1 != 0.0 or q.rvy2 != 0.0) and s.lvyka != 0.0
        """False when the κ-induced side force is 0 for every slip (RVY6 = 0: sin(atan 0))."""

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
        slide = kappa * kappa + tan_alpha * tan_alpha
        slide_kappa, slide_dir = kappa, tan_alpha  # the physical slips, before any clip/mirror
        spinning = kappa > 1.0 or kappa < -1.0
        if spinning:  # beyond a locked or a fully spinning wheel: the force of |κ| = 1
            kappa = 1.0 if kappa > 0.0 else -1.0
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
        svx = fz * (self.pvx1 + self.pvx2 * dfz) * scale_x
        fx0 = dx * sin(cphi) + svx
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
        svy = fz * (self.pvy1 + self.pvy2 * dfz) * scale_y
        fy0 = dy * sin(cy * atan(ba - ey * (ba - atan(ba)))) + svy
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
        fy = gyk * fy0
        if self.kappa_side:  # the κ-induced side force
            w = self.rvy4 * tan_alpha
            dvyk = dy * (self.rvy1 + self.rvy2 * dfz) / sqrt(1.0 + w * w)
            fy += dvyk * sin(self.rvy5 * atan(self.rvy6 * kappa)) * self.lvyka
        dfx = gxa * slope
        if dfx < 0.0 or spinning:
            dfx = 0.0
        if self.mirror:
            fy = -fy
        fx = gxa * fx0
        if slide > SLIDE_FROM * SLIDE_FROM:
            fx, fy = _towards_sliding(fx, fy, slide_kappa, slide_dir, sqrt(slide))
        ex_, ey_ = fx / (dx + abs(svx)), fy / (dy + abs(svy))
        ex2, ey2 = ex_ * ex_, ey_ * ey_
        over = ex2 + ey2 - 1.0
        if over > 0.0:  # beyond the friction ellipse of the pure-slip peaks
            both = sqrt(ex2 if ex2 < ey2 else ey2)  # the smaller share of its peak
            if both > COMBINED_FROM:
                s = (both - COMBINED_FROM) / (COMBINED_FULL - COMBINED_FROM)
                share = 1.0 if s >= 1.0 else s * s * (3.0 - 2.0 * s)
                scale = 1.0 / sqrt(1.0 + over * share)
                fx, fy, dfx = fx * scale, fy * scale, dfx * scale
        return fx, fy, dfx


def _towards_sliding(
    fx: float, fy: float, kappa: float, tan_alpha: float, sigma: float
) -> tuple[float, float]:
    """(Fx, Fy) turned towards (κ, −tan α) by the smoothstep of σ over SLIDE_FROM…SLIDE_FULL."""
    s = (sigma - SLIDE_FROM) / (SLIDE_FULL - SLIDE_FROM)
    w = 1.0 if s >= 1.0 else s * s * (3.0 - 2.0 * s)
    magnitude = math.hypot(fx, fy)
    now = math.atan2(fy, fx)
    turn = math.atan2(-tan_alpha, kappa) - now
    turn = math.atan2(sin(turn), cos(turn))  # the short way round
    angle = now + w * turn
    return magnitude * cos(angle), magnitude * sin(angle)


def _curve(b: float, c: float, e: float, x: float) -> float:
    """cos(C atan(B·x − E(B·x − atan B·x))): the combined-slip weighting curve."""
    bx = b * x
    return cos(c * atan(bx - e * (bx - atan(bx))))
