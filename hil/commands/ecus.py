"""``espsim ecus``: the ECU algorithms and components ``--ecu`` and a calibration can name."""

from __future__ import annotations

import argparse
import json
from typing import Any

DESCRIPTION = (
    "List the ECU algorithms (--ecu NAME) and the components a calibration can name "
    "([controller] yaw_controller, [estimator] side_slip): packaged ones and the entry "
    "points installed distributions declare. Any module:Class on the path works too."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``espsim ecus``."""
    parser.add_argument("--json", action="store_true", help="print the lists as JSON")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from importlib.metadata import entry_points

    from espsim.ecu.plugins import ECUS, SIDE_SLIP_ESTIMATORS, YAW_CONTROLLERS

    kinds: dict[str, list[dict[str, Any]]] = {}
    for kind in (ECUS, YAW_CONTROLLERS, SIDE_SLIP_ESTIMATORS):
        rows = [
            {"name": name, "source": "packaged", "target": target or "(built in)"}
            for name, target in kind.packaged.items()
        ]
        rows += [
            {"name": ep.name, "source": f"entry point ({ep.group})", "target": ep.value}
            for ep in entry_points(group=kind.group)
            if ep.name not in kind.packaged
        ]
        kinds[kind.what] = rows
    if args.json:
        print(json.dumps(kinds, indent=2))
        return 0
    for what, rows in kinds.items():
        print(f"{what}s:")
        for row in rows:
            print(f"  {row['name']:<12} {row['target']:<42} {row['source']}")
        print()
    print("Any importable module:Class works too (e.g. --ecu my_package.esp:MyEsp).")
    return 0
