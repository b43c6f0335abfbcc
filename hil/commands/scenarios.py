"""``espsim scenarios``: the packaged scenarios (and the manoeuvre kinds a file can use)."""

from __future__ import annotations

import argparse
import json
from typing import Any

DESCRIPTION = (
    "List the packaged scenarios; any TOML file with the same keys works "
    "wherever a scenario name does (--scenario my_test.toml)."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``espsim scenarios``."""
    parser.add_argument(
        "--json", action="store_true", help="print the scenarios and manoeuvre kinds as JSON"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from espsim.hil.scenarios.scenario import (
        MANEUVERS,
        SCENARIO_DIR,
        available_scenarios,
        load_scenario,
    )

    rows: list[dict[str, Any]] = []
    for name in available_scenarios():
        s = load_scenario(name)
        rows.append(
            {
                "name": name,
                "maneuver": s.maneuver,
                "speed_kph": s.initial_speed_kph,
                "duration_s": s.duration_s,
                "description": s.description,
                "file": str(s.path),
            }
        )
    if args.json:
        print(
            json.dumps(
                {"scenarios": rows, "maneuvers": {k: m.description for k, m in MANEUVERS.items()}},
                indent=2,
            )
        )
        return 0
    width = max(len(r["name"]) for r in rows)
    for r in rows:
        print(f"{r['name']:<{width}}  {r['description']}")
    print(f"\nfiles in {SCENARIO_DIR}; manoeuvre kinds for your own files:")
    for kind, m in MANEUVERS.items():
        print(f"  {kind:<24} {m.description}")
    return 0
