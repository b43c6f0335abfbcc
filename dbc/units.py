"""Physical constants and unit factors shared by every package: defined once, here."""

from __future__ import annotations

from typing import Final

GRAVITY: Final = 9.81
"""Standard gravity as the models and evaluations use it, m/s²."""

KPH_PER_MPS: Final = 3.6
"""km/h per m/s: ``speed_kph = speed_mps * KPH_PER_MPS``."""
