"""Tire models read from tire property files: Magic Formula 5.2 from ``.tir`` files.

``MagicFormula.from_tir(path)`` and ``.forces(kappa, alpha_rad, fz_n, mu_scale)``; not yet used
by the vehicle models (issue 13 wires them in).
"""

from espsim.plant.tires.magic_formula import MagicFormula
from espsim.plant.tires.tir import TirError, parse_tir, read_tir

__all__ = ["MagicFormula", "TirError", "parse_tir", "read_tir"]
