"""FMI: an FMU as the ECU under test (``--ecu-fmu ECU.fmu --fmu-map MAP.toml``) and the plant
exported as an FMU (``espsim export-fmu``).

- :mod:`espsim.hil.fmi.fmu_map` reads and checks the map file against the FMU and the DBC;
- :mod:`espsim.hil.fmi.fmu` loads and steps a co-simulation FMU with fmpy (FMI 2.0;
  :mod:`espsim.hil.fmi.fmu3` FMI 3.0);
- :mod:`espsim.hil.fmi.node` is the FMU ECU's CAN node (frames through espsim's codec);
- :mod:`espsim.hil.fmi.plant_slave` and :mod:`espsim.hil.fmi.export` make the plant FMU.

This module imports nothing heavy (the command-line parsers and :class:`~espsim.hil.loop.rig.Setup`
use :class:`EcuFmu`); fmpy and pythonfmu come with the extra ``espsim[fmi]`` (and pythonfmu3,
which espsim's tests use to build an FMI 3.0 FMU).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from espsim.dbc.errors import EspsimError

EXTRA = 'pip install "espsim[fmi]"'
"""How a user installs what this package needs."""


class FmiError(EspsimError):
    """An FMU or a map file that cannot be used; the message says which and why."""


def require(module: str, what: str) -> ModuleType:
    """``import module`` (fmpy or pythonfmu), or an :class:`FmiError` that names the extra."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise FmiError(
            f"{what} needs the Python package {module.partition('.')[0]}, which is not "
            f"installed: {EXTRA} ({exc})"
        ) from exc


@dataclass(frozen=True)
class EcuFmu:
    """An FMU as the ECU: the ``.fmu`` file and its map file (``--ecu-fmu``, ``--fmu-map``)."""

    fmu: Path
    map: Path

    @property
    def label(self) -> str:
        """How reports name the ECU: ``fmu:FILE``."""
        return f"fmu:{self.fmu.name}"

    def check(self) -> None:
        """Load the model description and the map and check them against each other and the
        DBC: an :class:`FmiError` naming the file, the entry and both sides when they do not
        fit (before any process starts)."""
        from espsim.dbc import Codec
        from espsim.hil.fmi.fmu import read_description
        from espsim.hil.fmi.fmu_map import load_map

        load_map(self.map, read_description(self.fmu), Codec().network)
