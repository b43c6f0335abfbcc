"""``--ecu-fmu`` and ``--fmu-map``: the options of ``espsim run`` and ``espsim ecu`` that put an
FMU in the ECU's place. Imports nothing heavy (every parser loads it)."""

from __future__ import annotations

import argparse
from pathlib import Path

from espsim.dbc.errors import ParameterError
from espsim.hil.fmi import EXTRA, EcuFmu


def add_fmu_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--ecu-fmu FILE`` and ``--fmu-map FILE`` (namespace ``ecu_fmu``, ``fmu_map``)."""
    group = parser.add_argument_group(f"FMU as the ECU (needs: {EXTRA})")
    group.add_argument(
        "--ecu-fmu",
        type=Path,
        metavar="ECU.fmu",
        help="an FMI 2.0 co-simulation FMU as the ECU, stepped every 10 ms (instead of --ecu)",
    )
    group.add_argument(
        "--fmu-map",
        type=Path,
        metavar="MAP.toml",
        help="with --ecu-fmu: which DBC signals feed the FMU's inputs and which of its outputs "
        "fill the ECU's messages",
    )


def ecu_fmu_from_args(args: argparse.Namespace) -> EcuFmu | None:
    """The FMU the options name, or None; a clear error for one option without the other or
    for ``--ecu-fmu`` with another ``--ecu``."""
    fmu, fmu_map = getattr(args, "ecu_fmu", None), getattr(args, "fmu_map", None)
    if fmu is None and fmu_map is None:
        return None
    if fmu is None or fmu_map is None:
        given, missing = ("--fmu-map", "--ecu-fmu") if fmu is None else ("--ecu-fmu", "--fmu-map")
        raise ParameterError(given, "", f"needs {missing} too")
    ecu = getattr(args, "ecu", "espsim")
    if ecu != "espsim":
        raise ParameterError("--ecu-fmu", "", f"the FMU is the ECU: do not give --ecu {ecu} too")
    return EcuFmu(fmu, fmu_map)
