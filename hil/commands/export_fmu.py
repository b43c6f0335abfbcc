"""``espsim export-fmu``: the plant as an FMI 2.0 co-simulation FMU for other FMI tools."""

from __future__ import annotations

import argparse
from pathlib import Path

from espsim.hil.commands.options import DEFAULT_VEHICLE, MU_RANGE, Range, ranged
from espsim.hil.fmi import EXTRA

DESCRIPTION = (
    "Export the plant (car, tires, drivetrain, hydraulic unit) as an FMI 2.0 co-simulation "
    "FMU built with pythonfmu: inputs steering-wheel angle, driver brake, throttle and the "
    "ESP's brake and torque requests; outputs the sensor signals (true values). The FMU runs "
    f"in a Python with espsim installed (fmpy, for one). Needs: {EXTRA}"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``espsim export-fmu``."""
    parser.add_argument(
        "--plant", type=Path, required=True, metavar="OUT.fmu", help="the FMU file to write"
    )
    parser.add_argument(
        "--vehicle",
        default=DEFAULT_VEHICLE,
        metavar="NAME_OR_FILE",
        help="packaged vehicle or TOML file, packed into the FMU (default: %(default)s); the "
        "FMU's parameter vehicle",
    )
    parser.add_argument(
        "--speed",
        default=80.0,
        metavar="KPH",
        **ranged(
            Range(0.0, 300.0, "km/h"),
            "default of the FMU's parameter initial_speed_kph (default: %(default)s)",
        ),
    )
    parser.add_argument(
        "--mu", **ranged(MU_RANGE, "default of the parameter mu (default: the vehicle's road)")
    )
    parser.add_argument(
        "--engine",
        action="store_true",
        help="default of engine_engaged: the drivetrain in gear (throttle_pct drives)",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from espsim.dbc.errors import ParameterError
    from espsim.hil.fmi.export import export_plant

    if args.plant.suffix != ".fmu":
        raise ParameterError("--plant", "", f"{args.plant}: give a file name ending in .fmu")
    path = export_plant(
        args.plant,
        vehicle=args.vehicle,
        initial_speed_kph=args.speed,
        mu=args.mu,
        engine_engaged=args.engine,
    )
    print(f"wrote {path} (FMI 2.0 co-simulation, model EspsimPlant, vehicle {args.vehicle})")
    return 0
