"""``espsim series``: the FMVSS 126 sine-with-dwell series, ESP off and on, in lockstep."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from typing import TYPE_CHECKING, Any

from espsim.hil.commands.options import add_scenario_arguments

if TYPE_CHECKING:
    from espsim.hil.scenarios.scenario import Scenario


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
        "--max-a", type=float, metavar="K", help="stop at K x A instead of the FMVSS limit"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=run)


def amplitudes(a_ref: float, max_a: float | None = None) -> list[tuple[float, float]]:
    """(multiple of A, degrees): 1.5 A, 2 A, … up to 6.5 A or 270°, whichever is greater."""
    top = max_a * a_ref if max_a is not None else max(6.5 * a_ref, 270.0)
    out = []
    k = 1.5
    while k * a_ref <= top + 1e-9:
        out.append((k, k * a_ref))
        k += 0.5
    if max_a is None and out and out[-1][1] < top - 1e-6:
        out.append((top / a_ref, top))  # the series ends at the limit itself
    return out


def series_scenario(base: Scenario, k: float, direction: str, top_deg: float) -> Scenario:
    """The sine with dwell at ``k`` × A, first towards ``direction``, at most ``top_deg``.
    Given as a multiple of A, so the evaluation knows A (the 1.83 m displacement from 5 A)."""
    params = dataclasses.replace(
        base.params,
        amplitude_deg=None,
        amplitude_a=k,
        direction=direction,
        max_amplitude_deg=top_deg,
    )
    return dataclasses.replace(base, params=params)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from espsim.ecu.calibration import load_calibration
    from espsim.hil.loop.run import RunConfig, metrics, run_lockstep
    from espsim.hil.scenarios.scenario import load_scenario, reference_amplitude
    from espsim.plant.vehicle import load_vehicle

    vehicle = load_vehicle(args.vehicle)
    if args.mu is not None:
        vehicle = vehicle.with_mu(args.mu)
    calibration = load_calibration(args.calibration or vehicle.name)
    base = load_scenario("sine-with-dwell")
    a_ref = reference_amplitude(vehicle)
    steps = amplitudes(a_ref, args.max_a)
    rows: list[dict[str, Any]] = []
    jobs = [
        (k, deg, d, esp) for k, deg in steps for d in ("left", "right") for esp in (False, True)
    ]
    top = max(deg for _, deg in steps) if steps else 0.0
    for k, deg, direction, esp in tqdm(
        jobs, desc="sine with dwell", unit="run", file=sys.stderr, disable=None
    ):
        scenario = series_scenario(base, k, direction, top)
        cfg = RunConfig(scenario, vehicle, calibration, esp=esp, seed=args.seed)
        report = metrics(cfg, run_lockstep(cfg))
        m = report["metrics"]
        rows.append(
            {
                "amplitude_a": k,
                "amplitude_deg": deg,
                "direction": direction,
                "esp": esp,
                "yaw_rate_ratio_1s": m.get("yaw_rate_ratio_1s"),
                "yaw_rate_ratio_1_75s": m.get("yaw_rate_ratio_1_75s"),
                "lateral_displacement_m": m.get("lateral_displacement_m"),
                "verdict": report["verdict"],
            }
        )
    off_fails = any(r["verdict"] != "pass" for r in rows if not r["esp"])
    on_passes = all(r["verdict"] == "pass" for r in rows if r["esp"])
    summary = {
        "vehicle": vehicle.name,
        "mu": vehicle.road.mu,
        "calibration": calibration.name,
        "reference_amplitude_deg": a_ref,
        "runs": rows,
        "esp_off_fails": off_fails,
        "esp_on_passes": on_passes,
    }
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print_table(summary)
    return 0 if on_passes else 1


def print_table(summary: dict[str, Any]) -> None:
    print(
        f"{summary['vehicle']}, mu {summary['mu']:g}, calibration {summary['calibration']}, "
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

        def cell(r: dict[str, Any]) -> str:
            def num(key: str, width: int) -> str:  # null in the JSON: infinite or not measured
                v = r[key]
                return f"{v:{width}.2f}" if v is not None else f"{'-':>{width}}"

            return (
                f"{num('yaw_rate_ratio_1s', 6)} / {num('yaw_rate_ratio_1_75s', 5)}, "
                f"{num('lateral_displacement_m', 4)} m"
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
