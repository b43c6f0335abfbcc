"""Magic Formula 5.2 tire forces (the PAC2002 equation set), from a ``.tir`` property file.

Pure and combined slip for Fx and Fy with load sensitivity (through ``dfz``), camber zero, no
turn slip; equations as in Pacejka, *Tire and Vehicle Dynamics* (2nd/3rd ed., section 4.3.2,
the "MF-Tyre 5.2" set). Plain floats: one call per wheel per step.

Sign conventions (ISO-W, as MF 5.2 ``.tir`` files are fitted): x forward, y left, z up, in
the wheel's frame. Slip ratio ``kappa = (ω·R − vx) / |vx|`` (negative when braking); slip
angle ``alpha = atan(vy / |vx|)`` of the wheel centre's velocity (positive when the wheel
slides to the left). A normal tire has ``PKY1 < 0``, so ``Fy`` opposes ``alpha``, and
``PKX1 > 0``, so ``Fx`` has the sign of ``kappa``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

from espsim.plant.tires.tir import Sections, TirError, read_tir

T = TypeVar("T")

EPS = 1e-9
"""Keeps B finite where C·D is zero (no load)."""
SUPPORTED_FITTYP = (6, 21, 52)
"""FITTYP values of the MF 5.2 / PAC2002 equation set."""
RADIANS = ("radians", "radian")
"""[UNITS] ANGLE: both spellings are in use (MF-Tool writes 'radians', Adams 'radian')."""


@dataclass(frozen=True)
class Longitudinal:
    """[LONGITUDINAL_COEFFICIENTS] of MF 5.2 (the camber term PDX3 and the relaxation
    PTX1..3 are read but not used here)."""

    pcx1: float
    pdx1: float
    pdx2: float
    pex1: float
    pex2: float
    pex3: float
    pex4: float
    pkx1: float
    pkx2: float
    pkx3: float
    phx1: float
    phx2: float
    pvx1: float
    pvx2: float
    rbx1: float
    rbx2: float
    rcx1: float
    rex1: float
    rex2: float
    rhx1: float
    pdx3: float = 0.0
    ptx1: float = 0.0
    ptx2: float = 0.0
    ptx3: float = 0.0


@dataclass(frozen=True)
class Lateral:
    """[LATERAL_COEFFICIENTS] of MF 5.2 (camber terms default to 0 and are not used)."""

    pcy1: float
    pdy1: float
    pdy2: float
    pey1: float
    pey2: float
    pey3: float
    pky1: float
    pky2: float
    phy1: float
    phy2: float
    pvy1: float
    pvy2: float
    rby1: float
    rby2: float
    rby3: float
    rcy1: float
    rey1: float
    rey2: float
    rhy1: float
    rhy2: float
    rvy1: float
    rvy2: float
    rvy4: float
    rvy5: float
    rvy6: float
    pdy3: float = 0.0
    pey4: float = 0.0
    pky3: float = 0.0
    phy3: float = 0.0
    pvy3: float = 0.0
    pvy4: float = 0.0
    rvy3: float = 0.0
    pty1: float = 0.0
    pty2: float = 0.0


@dataclass(frozen=True)
class Scaling:
    """[SCALING_COEFFICIENTS]: every λ is 1 unless the file says otherwise."""

    lfzo: float = 1.0
    lcx: float = 1.0
    lmux: float = 1.0
    lex: float = 1.0
    lkx: float = 1.0
    lhx: float = 1.0
    lvx: float = 1.0
    lgax: float = 1.0
    lcy: float = 1.0
    lmuy: float = 1.0
    ley: float = 1.0
    lky: float = 1.0
    lhy: float = 1.0
    lvy: float = 1.0
    lgay: float = 1.0
    ltr: float = 1.0
    lres: float = 1.0
    lgaz: float = 1.0
    lxal: float = 1.0
    lyka: float = 1.0
    lvyka: float = 1.0
    ls: float = 1.0
    lsgkp: float = 1.0
    lsgal: float = 1.0
    lgyr: float = 1.0
    lmx: float = 1.0
    lvmx: float = 1.0
    lmy: float = 1.0
    lmuv: float = 1.0


def _section(cls: type[T], sections: Sections, name: str, file: str, *, strict: bool = True) -> T:
    """``cls`` from the numbers of section ``name``: a missing required key or (``strict``) an
    unknown key raises :class:`TirError` with the file, the section, the key and the value."""
    table = sections.get(name)
    fields = {f.name.upper(): f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    required = [k for k, f in fields.items() if f.default is dataclasses.MISSING]
    if table is None:
        if required:
            raise TirError(file, f"[{name}]", "missing section")
        return cls()
    if strict:
        unknown = sorted(set(table) - set(fields))
        if unknown:
            key = unknown[0]
            raise TirError(
                file, f"[{name}] {key}", f"unknown keyword (= {table[key]!r}) for MF 5.2"
            )
    missing = [k for k in required if k not in table]
    if missing:
        raise TirError(file, f"[{name}] {missing[0]}", "missing (required by MF 5.2)")
    values = {}
    for key, value in table.items():
        if key not in fields:
            continue
        if not isinstance(value, float) or not math.isfinite(value):
            raise TirError(file, f"[{name}] {key}", f"{value!r} is not a finite number")
        values[fields[key].name] = value
    return cls(**values)


def _number(sections: Sections, section: str, key: str, file: str) -> float:
    value = sections.get(section, {}).get(key)
    if value is None:
        raise TirError(file, f"[{section}] {key}", "missing (required by MF 5.2)")
    if not isinstance(value, float) or not math.isfinite(value) or value <= 0:
        raise TirError(file, f"[{section}] {key}", f"{value!r} must be a number > 0")
    return value


def _check_model(sections: Sections, file: str) -> None:
    fittyp = sections.get("MODEL", {}).get("FITTYP")
    if fittyp is not None and fittyp not in SUPPORTED_FITTYP:
        raise TirError(
            file, "[MODEL] FITTYP", f"{fittyp!r}: only MF 5.2 / PAC2002 (FITTYP 6, 21, 52)"
        )
    units = sections.get("UNITS", {})
    for key, wanted in (("LENGTH", ("meter",)), ("FORCE", ("newton",)), ("ANGLE", RADIANS)):
        value = units.get(key)
        if value is not None and str(value).lower() not in wanted:
            raise TirError(file, f"[UNITS] {key}", f"{value!r}: only '{wanted[0]}' is read")


@dataclass(frozen=True)
class MagicFormula:
    """One tire: MF 5.2 coefficients and its nominal load and radius."""

    fz_nominal_n: float
    """FNOMIN, N."""
    unloaded_radius_m: float
    """UNLOADED_RADIUS, m."""
    longitudinal: Longitudinal
    lateral: Lateral
    scaling: Scaling
    source: str = ""
    """The file it was read from."""

    @classmethod
    def from_tir(cls, path: str | Path) -> MagicFormula:
        """Read a ``.tir`` file; every problem names the file, section, key and value."""
        file = str(path)
        sections = read_tir(path)
        _check_model(sections, file)
        return cls(
            _number(sections, "VERTICAL", "FNOMIN", file),
            _number(sections, "DIMENSION", "UNLOADED_RADIUS", file),
            _section(Longitudinal, sections, "LONGITUDINAL_COEFFICIENTS", file),
            _section(Lateral, sections, "LATERAL_COEFFICIENTS", file),
            _section(Scaling, sections, "SCALING_COEFFICIENTS", file, strict=False),
            file,
        )

    # -- pure slip -------------------------------------------------------------------------
    def _dfz(self, fz: float) -> tuple[float, float]:
        fz0 = self.fz_nominal_n * self.scaling.lfzo
        return fz0, (fz - fz0) / fz0

    def pure_fx(self, kappa: float, fz_n: float, mu_scale: float = 1.0) -> float:
        """Fx0 (N) at slip ratio ``kappa`` and load ``fz_n`` without side slip."""
        if fz_n <= 0.0:
            return 0.0
        p, s = self.longitudinal, self.scaling
        _, dfz = self._dfz(fz_n)
        kx = kappa + (p.phx1 + p.phx2 * dfz) * s.lhx
        cx = p.pcx1 * s.lcx
        mux = (p.pdx1 + p.pdx2 * dfz) * s.lmux * mu_scale
        dx = mux * fz_n
        ex = (p.pex1 + p.pex2 * dfz + p.pex3 * dfz * dfz) * (1.0 - p.pex4 * _sign(kx)) * s.lex
        ex = min(ex, 1.0)
        stiffness = fz_n * (p.pkx1 + p.pkx2 * dfz) * math.exp(p.pkx3 * dfz) * s.lkx
        bx = stiffness / (cx * dx + EPS)
        svx = fz_n * (p.pvx1 + p.pvx2 * dfz) * s.lvx * s.lmux * mu_scale
        bk = bx * kx
        return dx * math.sin(cx * math.atan(bk - ex * (bk - math.atan(bk)))) + svx

    def pure_fy(self, alpha_rad: float, fz_n: float, mu_scale: float = 1.0) -> float:
        """Fy0 (N) at slip angle ``alpha_rad`` and load ``fz_n`` without longitudinal slip."""
        if fz_n <= 0.0:
            return 0.0
        return self._pure_fy(math.tan(alpha_rad), fz_n, mu_scale)[0]

    def _pure_fy(self, alpha_star: float, fz: float, mu_scale: float) -> tuple[float, float]:
        """(Fy0, μy) at α* = tan α."""
        p, s = self.lateral, self.scaling
        fz0, dfz = self._dfz(fz)
        ay = alpha_star + (p.phy1 + p.phy2 * dfz) * s.lhy
        cy = p.pcy1 * s.lcy
        muy = (p.pdy1 + p.pdy2 * dfz) * s.lmuy * mu_scale
        dy = muy * fz
        ey = min((p.pey1 + p.pey2 * dfz) * (1.0 - p.pey3 * _sign(ay)) * s.ley, 1.0)
        stiffness = p.pky1 * fz0 * math.sin(2.0 * math.atan(fz / (p.pky2 * fz0))) * s.lky
        by = stiffness / (cy * dy + EPS)
        svy = fz * (p.pvy1 + p.pvy2 * dfz) * s.lvy * s.lmuy * mu_scale
        ba = by * ay
        return dy * math.sin(cy * math.atan(ba - ey * (ba - math.atan(ba)))) + svy, muy

    # -- combined slip ----------------------------------------------------------------------
    def forces(
        self, kappa: float, alpha_rad: float, fz_n: float, mu_scale: float = 1.0
    ) -> tuple[float, float]:
        """(Fx, Fy) in N at slip ratio ``kappa``, slip angle ``alpha_rad`` and load ``fz_n``
        (no force without load); ``mu_scale`` scales the road friction (λμx, λμy)."""
        if fz_n <= 0.0:
            return 0.0, 0.0
        px, py = self.longitudinal, self.lateral
        _, dfz = self._dfz(fz_n)
        alpha_star = math.tan(alpha_rad)
        fx0 = self.pure_fx(kappa, fz_n, mu_scale)
        fy0, muy = self._pure_fy(alpha_star, fz_n, mu_scale)
        # Fx: weighted by side slip
        bxa = px.rbx1 * math.cos(math.atan(px.rbx2 * kappa)) * self.scaling.lxal
        cxa = px.rcx1
        exa = min(px.rex1 + px.rex2 * dfz, 1.0)
        gxa = _weight(bxa, cxa, exa, alpha_star + px.rhx1, px.rhx1)
        # Fy: weighted by longitudinal slip, plus the κ-induced ply-steer force
        byk = py.rby1 * math.cos(math.atan(py.rby2 * (alpha_star - py.rby3))) * self.scaling.lyka
        cyk = py.rcy1
        eyk = min(py.rey1 + py.rey2 * dfz, 1.0)
        shyk = py.rhy1 + py.rhy2 * dfz
        gyk = _weight(byk, cyk, eyk, kappa + shyk, shyk)
        dvyk = muy * fz_n * (py.rvy1 + py.rvy2 * dfz) * math.cos(math.atan(py.rvy4 * alpha_star))
        svyk = dvyk * math.sin(py.rvy5 * math.atan(py.rvy6 * kappa)) * self.scaling.lvyka
        return gxa * fx0, gyk * fy0 + svyk


def _weight(b: float, c: float, e: float, slip: float, shift: float) -> float:
    """G = cos(C atan(B·s − E(B·s − atan B·s))) normalised to 1 at ``slip == shift``."""
    return _cosine_curve(b, c, e, slip) / _cosine_curve(b, c, e, shift)


def _cosine_curve(b: float, c: float, e: float, x: float) -> float:
    bx = b * x
    return math.cos(c * math.atan(bx - e * (bx - math.atan(bx))))


def _sign(x: float) -> float:
    return 1.0 if x >= 0.0 else -1.0
