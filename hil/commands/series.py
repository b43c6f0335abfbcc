"""``espsim series``: the FMVSS 126 sine-with-dwell series, ESP off and on, in lockstep."""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING

from espsim.dbc.limits import MAX_SERIES_A, MIN_SERIES_A
from espsim.hil.commands.campaign import WORKERS_RANGE
from espsim.hil.commands.options import Range, add_ecu_argument, add_scenario_arguments, ranged

if TYPE_CHECKING:
    from espsim.hil.scenarios.series import SeriesReport, SeriesRun


DESCRIPTION = (
    "Run the sine with dwell from 1.5 A in 0.5 A steps up to 6.5 A or 270 deg, "
    "whichever is greater (FMVSS 126 S7.9), left and right first, with the ESP off and on, "
    "in lockstep; ESP off should fail somewhere, ESP on must pass everywhere."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``espsim series``."""
    add_scenario_arguments(
        parser, scenario=False, duration=False, mu_help="road friction (default: the vehicle's)"
    )
    parser.add_argument(
        "--max-a",
        metavar="K",
        **ranged(
            Range(MIN_SERIES_A, MAX_SERIES_A, "x A"),
            "stop at K x A instead of the FMVSS limit (the series starts at 1.5 A)",
        ),
    )
    add_ecu_argument(parser)
    parser.add_argument(
        "--workers",
        metavar="N",
        **ranged(WORKERS_RANGE, "local worker processes (default: every core; 1: in this process)"),
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """The series as a packaged campaign (:func:`espsim.hil.scenarios.series.series_runs`)
    on the local pool; the table (or JSON) of the whole series, as before campaigns."""
    import os

    from espsim.hil.scenarios.series import run_series

    workers = int(args.workers) if args.workers is not None else (os.cpu_count() or 1)
    summary = run_series(
        args.vehicle,
        args.calibration,
        mu=args.mu,
        max_a=args.max_a,
        seed=args.seed,
        ecu=args.ecu,
        workers=workers,
    )
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print_table(summary)
    return 0 if summary["esp_on_passes"] else 1


def print_table(summary: SeriesReport) -> None:
    print(
        f"{summary['vehicle']}, mu {summary['mu']:g}, calibration {summary['calibration']}, "
        f"ECU {summary['ecu_algorithm']}, "
        f"A = {summary['reference_amplitude_deg']:.1f} deg"
    )
    print()
    head = (
        "amplitude",
        "dir",
        "ESP off: ratio 1 s / 1.75 s, Y",
        "verdict",
        "ESP on: ratio 1 s / 1.75 s, Y",
        "verdict",
    )
    print(f"{head[0]:<15} {head[1]:<5} {head[2]:<32} {head[3]:<8} {head[4]:<32} {head[5]}")
    runs = summary["runs"]
    for off, on in zip(runs[0::2], runs[1::2], strict=True):

        def cell(r: SeriesRun) -> str:
            def num(v: float | None, width: int) -> str:  # null: infinite or not measured
                return f"{v:{width}.2f}" if v is not None else f"{'-':>{width}}"

            return (
                f"{num(r['yaw_rate_ratio_1s'], 6)} / {num(r['yaw_rate_ratio_1_75s'], 5)}, "
                f"{num(r['lateral_displacement_m'], 4)} m"
            )

        amp = f"{off['amplitude_a']:.1f} A {off['amplitude_deg']:5.1f}°"
        print(
            f"{amp:<15} {off['direction']:<5} {cell(off):<32} {off['verdict']:<8} "
            f"{cell(on):<32} {on['verdict']}"
        )
    print()
    print(
        f"ESP off fails: {'yes' if summary['esp_off_fails'] else 'NO'}; "
        f"ESP on passes every run: {'yes' if summary['esp_on_passes'] else 'NO'}"
    )
