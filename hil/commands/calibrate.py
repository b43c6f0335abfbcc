"""``espsim calibrate``: the LQR gain schedule and filter settings of an ECU calibration."""

from __future__ import annotations

import argparse
import dataclasses
import json
from typing import Any

from espsim.hil.commands.options import Range, ranged

SPEED_RANGE = Range(0.1, 100.0, "m/s")

DESCRIPTION = (
    "Solve the LQR (scipy.linalg.solve_continuous_are) on the calibration's bicycle model at "
    "the friction limit over its speed table, or at one speed, and print the gains with the "
    "Kalman filter settings."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``espsim calibrate``."""
    parser.add_argument(
        "--calibration",
        default="article",
        metavar="NAME_OR_FILE",
        help="packaged calibration name or TOML file (default: %(default)s)",
    )
    parser.add_argument("--speed", metavar="MPS", **ranged(SPEED_RANGE, "only this speed, m/s"))
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=run)


def calibration_report(name: str, speed: float | None = None) -> dict[str, Any]:
    """JSON-ready gain schedule (or the gain at ``speed``) and filter settings."""
    from espsim.ecu.calibration import load_calibration
    from espsim.ecu.gains import GainSchedule, design_model, lqr_gain

    cal = load_calibration(name)
    c = cal.controller
    if speed is not None:
        if not SPEED_RANGE.contains(speed):
            from espsim.dbc.errors import ParameterError

            raise ParameterError("--speed", "", f"{speed!r} is outside {SPEED_RANGE}")
        k = lqr_gain(design_model(cal.vehicle, c), speed, c.q_vy, c.q_r, c.r_mz)
        schedule = [{"speed_mps": speed, "K": [list(k)]}]
    else:
        table = GainSchedule.build(cal.vehicle, c)
        schedule = [
            {"speed_mps": v, "K": [list(k)]}
            for v, k in zip(table.speeds_mps, table.gains, strict=True)
        ]
    return {
        "calibration": cal.name,
        "lqr": {
            "Q": [[c.q_vy, 0.0], [0.0, c.q_r]],
            "R": [[c.r_mz]],
            "cornering_stiffness_scale": c.cornering_stiffness_scale,
            "limit_rear_stiffness_scale": c.limit_rear_stiffness_scale,
        },
        "gain_schedule": schedule,
        "filter": dataclasses.asdict(cal.estimator),
        "understeer_gradient": cal.vehicle.understeer_gradient,
    }


def run(args: argparse.Namespace) -> int:
    report = calibration_report(args.calibration, args.speed)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    lqr = report["lqr"]
    print(
        f"calibration {report['calibration']}: LQR on the bicycle model with cornering "
        f"stiffness x {lqr['cornering_stiffness_scale']:g} (rear x "
        f"{lqr['limit_rear_stiffness_scale']:g} more: at the friction limit), "
        f"Q = diag({lqr['Q'][0][0]:g}, {lqr['Q'][1][1]:g}), R = {lqr['R'][0][0]:g}"
    )
    print()
    print(f"{'speed m/s':>9}  {'K_vy (N·s)':>12}  {'K_r (N·m·s)':>12}")
    for row in report["gain_schedule"]:
        k_vy, k_r = row["K"][0]
        print(f"{row['speed_mps']:>9g}  {k_vy:>12.3f}  {k_r:>12.3f}")
    print()
    print("filter: " + ", ".join(f"{k} = {v}" for k, v in report["filter"].items()))
    return 0
