"""Magic Formula 5.2 tire forces from a .tir file (espsim.plant.tires), on a synthetic test
tire with round coefficients (tests/plant/data/test_tire.tir)."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from espsim.plant.tires import MagicFormula, TirError, parse_tir

TIR = Path(__file__).parent / "data" / "test_tire.tir"
TIRE = MagicFormula.from_tir(TIR)
FZ = 4000.0  # the file's FNOMIN


def _argmax(f, grid: np.ndarray) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    values = np.array([f(x) for x in grid])
    i = int(np.argmax(values))
    return float(grid[i]), float(values[i])


def test_the_file_is_read() -> None:
    assert TIRE.fz_nominal_n == 4000.0
    assert TIRE.unloaded_radius_m == 0.313
    assert TIRE.longitudinal.pkx1 == 20.0
    assert TIRE.lateral.pky1 == -20.0
    assert TIRE.source == str(TIR)


def test_pure_slip_peaks_are_where_the_coefficients_put_them() -> None:
    """With E = 0 and no shifts, y = D sin(C atan(B x)) peaks at B·x = tan(π / 2C), y = D."""
    p, q = TIRE.longitudinal, TIRE.lateral
    dx = p.pdx1 * FZ
    bx = FZ * p.pkx1 / (p.pcx1 * dx)
    kappa, fx = _argmax(lambda k: TIRE.pure_fx(k, FZ), np.linspace(0.0, 1.0, 20001))
    assert kappa == pytest.approx(math.tan(math.pi / (2 * p.pcx1)) / bx, abs=1e-4)
    assert fx == pytest.approx(dx, rel=1e-6)
    dy = q.pdy1 * FZ
    ky = q.pky1 * FZ * math.sin(2 * math.atan(1 / q.pky2))
    by = ky / (q.pcy1 * dy)
    alpha, fy = _argmax(lambda a: -TIRE.pure_fy(a, FZ), np.radians(np.linspace(0, 30, 30001)))
    assert math.tan(alpha) == pytest.approx(math.tan(math.pi / (2 * q.pcy1)) / abs(by), abs=1e-4)
    assert fy == pytest.approx(dy, rel=1e-6)
    assert 5.0 < math.degrees(alpha) < 20.0  # a real tire's peak, not seed 001's 24°


def test_iso_signs_braking_and_sliding_left_give_negative_forces() -> None:
    fx, fy = TIRE.forces(-0.05, math.radians(3.0), FZ)
    assert fx < 0.0  # braking
    assert fy < 0.0  # the wheel slides left (vy > 0): the force points right
    assert TIRE.forces(0.05, -math.radians(3.0), FZ) == pytest.approx((-fx, -fy), rel=1e-9)


def test_load_sensitivity_lowers_friction_and_cornering_stiffness_per_load() -> None:
    def mu_peak(fz: float) -> float:
        return _argmax(lambda k: TIRE.pure_fx(k, fz), np.linspace(0, 1, 2001))[1] / fz

    assert mu_peak(8000.0) < mu_peak(4000.0) < mu_peak(2000.0)
    stiffness = [-TIRE.pure_fy(1e-4, fz) / 1e-4 / fz for fz in (2000.0, 4000.0, 8000.0)]
    assert stiffness[0] > stiffness[1] > stiffness[2]
    assert 15.0 <= stiffness[1] <= 25.0  # Cα/Fz of a passenger tire, 1/rad


def test_road_friction_scales_the_peak() -> None:
    grid = np.linspace(0, 0.3, 30001)  # the peak moves to smaller slip on ice: a fine grid
    dry = _argmax(lambda k: TIRE.pure_fx(k, FZ), grid)[1]
    ice = _argmax(lambda k: TIRE.pure_fx(k, FZ, mu_scale=0.2), grid)[1]
    assert ice == pytest.approx(0.2 * dry, rel=1e-6)


def test_combined_slip_takes_side_force_away_as_the_wheel_slips() -> None:
    alpha = math.radians(5.0)
    side = [abs(TIRE.forces(k, alpha, FZ)[1]) for k in (0.0, -0.05, -0.1, -0.2, -0.5, -1.0)]
    assert all(a > b for a, b in itertools.pairwise(side))
    drive = [abs(TIRE.forces(-0.1, math.radians(a), FZ)[0]) for a in (0.0, 2.0, 5.0, 10.0, 20.0)]
    assert all(a > b for a, b in itertools.pairwise(drive))
    assert TIRE.forces(0.0, alpha, FZ)[1] == pytest.approx(TIRE.pure_fy(alpha, FZ))
    assert TIRE.forces(-0.1, 0.0, FZ)[0] == pytest.approx(TIRE.pure_fx(-0.1, FZ))


def test_a_locked_wheel_brakes_below_the_peak_against_its_sliding() -> None:
    alpha = math.radians(30.0)
    fx, fy = TIRE.forces(-1.0, alpha, FZ)  # locked: it slides along its velocity
    sliding = math.atan2(math.tan(alpha), 1.0)  # direction of the contact patch's velocity
    off = abs(math.degrees(math.atan2(-fy, -fx) - sliding))
    assert off < 10.0  # 5.0° with this test tire
    peak = _argmax(lambda k: TIRE.pure_fx(k, FZ), np.linspace(0, 1, 2001))[1]
    assert math.hypot(fx, fy) < 0.8 * peak  # no μ-slip peak at full lock


def test_no_load_no_force_and_finite_everywhere() -> None:
    assert TIRE.forces(-0.2, 0.1, 0.0) == (0.0, 0.0)
    assert TIRE.forces(-0.2, 0.1, -50.0) == (0.0, 0.0)
    for kappa in (-1.0, -0.3, 0.0, 0.3, 1.0, 5.0):
        for alpha in (-1.5, -0.5, 0.0, 0.5, 1.5):
            for fz in (10.0, 4000.0, 20000.0):
                assert all(math.isfinite(f) for f in TIRE.forces(kappa, alpha, fz))


# -- the file format ----------------------------------------------------------------------
def _edited(tmp_path: Path, old: str, new: str) -> Path:
    text = TIR.read_text()
    assert old in text
    path = tmp_path / "edited.tir"
    path.write_text(text.replace(old, new, 1))
    return path


def test_comments_quotes_and_sections_parse() -> None:
    sections = parse_tir(
        "! header comment\n[MODEL]\nTYRESIDE = 'LEFT $ not a comment' $ a comment\n"
        "$-----\n[vertical]\nfnomin = 4e3\n"
    )
    assert sections == {
        "MODEL": {"TYRESIDE": "LEFT $ not a comment"},
        "VERTICAL": {"FNOMIN": 4000.0},
    }


def _line(key: str, value: str) -> str:
    """A line of the test file, aligned as it is written there."""
    return f"{key:<25}= {value}"


BAD = [  # (line in the file, replaced by, the error's text)
    (_line("PKX1", "20"), _line("PKX11", "20"), r"\[LONGITUDINAL_COEFFICIENTS\] PKX11: unknown"),
    (_line("PKY1", "-20") + "\n", "", r"\[LATERAL_COEFFICIENTS\] PKY1: missing"),
    (_line("FNOMIN", "4000"), _line("FNOMIN", "-4000"), r"FNOMIN: -4000.0 must be a number > 0"),
    (_line("PCX1", "1.65"), _line("PCX1", "'x'"), r"PCX1: 'x' is not a finite number"),
    (_line("PCX1", "1.65"), _line("PCX1", "1,65"), r"PCX1: '1,65' is neither a number"),
    (_line("FITTYP", "52"), _line("FITTYP", "61"), r"FITTYP: 61.0: only MF 5.2"),
    (_line("FORCE", "'newton'"), _line("FORCE", "'kN'"), r"\[UNITS\] FORCE: 'kN'"),
    (_line("RBX1", "12"), "RBX1 12", r"line \d+: not a \[SECTION\] or KEY = value"),
    (_line("RBX2", "10"), "RBX1 = 3", r"RBX1: line \d+: the key appears twice"),
]


@pytest.mark.parametrize(("old", "new", "message"), BAD)
def test_bad_files_name_the_file_section_key_and_value(
    tmp_path: Path, old: str, new: str, message: str
) -> None:
    path = _edited(tmp_path, old, new)
    with pytest.raises(TirError, match=message) as info:
        MagicFormula.from_tir(path)
    assert str(path) in str(info.value)


def test_a_missing_file_names_itself(tmp_path: Path) -> None:
    with pytest.raises(TirError, match=r"nope\.tir: cannot read"):
        MagicFormula.from_tir(tmp_path / "nope.tir")
