"""``espsim analyze``: understeer gradient, characteristic or critical speed, poles, plots."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from espsim.dbc.units import KPH_PER_MPS
from espsim.hil.commands.options import Range, ranged

if TYPE_CHECKING:
    from espsim.plant.vehicle import Vehicle

DEFAULT_SPEEDS_KPH = (65.0, 135.0)


DESCRIPTION = (
    "Understeer gradient, characteristic or critical speed and the poles of the "
    "linear bicycle model at each speed; --plot writes the step-steer comparison of the "
    "vehicle (linear vs bilinear tires, constant steer) as PNG."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``espsim analyze``."""
    parser.add_argument(
        "--vehicle",
        default="assignment",
        help="packaged vehicle name or TOML file (default: %(default)s, the "
        "1780 kg autonomous-vehicle platform)",
    )
    parser.add_argument(
        "--speed-kph",
        action="append",
        dest="speeds",
        metavar="KPH",
        **ranged(
            Range(1.0, 400.0, "km/h"),
            "speed to analyse, km/h; repeat for several (default: 65 and 135)",
        ),
    )
    parser.add_argument(
        "--tires",
        action="store_true",
        help="the tire instead: Fx(κ) and Fy(α) at each axle's static load (magic-formula "
        "vehicles); --plot writes the curves at three loads and the friction ellipse",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plot", type=Path, metavar="DIR", help="write the comparison PNG here")
    parser.add_argument(
        "--delta-rad",
        default=0.04,
        **ranged(Range(-0.5, 0.5, "rad"), "road-wheel angle of the plots (default: 0.04)"),
    )
    parser.add_argument(
        "--duration",
        default=10.0,
        metavar="S",
        **ranged(Range(0.1, 60.0, "s"), "simulated seconds in the plots (default: 10)"),
    )
    parser.set_defaults(func=run)


def analysis(vehicle: Vehicle, speeds_kph: list[float]) -> dict[str, Any]:
    """The JSON-ready analysis of ``vehicle`` at ``speeds_kph``."""
    from espsim.plant.analysis import characteristic_speed, critical_speed, kph_to_mps, poles

    entries = []
    for kph in speeds_kph:
        p = poles(vehicle, kph_to_mps(kph))
        entries.append(
            {
                "speed_kph": kph,
                "poles": [{"re": z.real, "im": z.imag} for z in p],
                "stable": all(z.real < 0 for z in p),
            }
        )
    kus = vehicle.understeer_gradient
    return {
        "vehicle": vehicle.name,
        "understeer_gradient": kus,
        "behaviour": "understeer" if kus > 0 else "oversteer" if kus < 0 else "neutral",
        "wheelbase_m": vehicle.wheelbase_m,
        "characteristic_speed_mps": characteristic_speed(vehicle),
        "critical_speed_mps": critical_speed(vehicle),
        "poles": entries,
    }


def run(args: argparse.Namespace) -> int:
    speeds = args.speeds or list(DEFAULT_SPEEDS_KPH)
    from espsim.plant.vehicle import load_vehicle

    vehicle = load_vehicle(args.vehicle)
    if args.tires:
        return _run_tires(vehicle, args)
    result = analysis(vehicle, speeds)
    if args.plot is not None:
        from espsim.hil.report.plots import plot_step_comparison

        path = plot_step_comparison(vehicle, speeds, args.plot, args.delta_rad, args.duration)
        result["plot"] = str(path)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"vehicle {result['vehicle']}: wheelbase {result['wheelbase_m']:.3f} m")
    print(
        f"understeer gradient Kus = {result['understeer_gradient']:.7f} rad/(m/s^2) "
        f"({result['behaviour']})"
    )
    if result["characteristic_speed_mps"] is not None:
        v = result["characteristic_speed_mps"]
        print(f"characteristic speed {v:.2f} m/s ({v * KPH_PER_MPS:.1f} km/h)")
    if result["critical_speed_mps"] is not None:
        v = result["critical_speed_mps"]
        print(f"critical speed {v:.2f} m/s ({v * KPH_PER_MPS:.1f} km/h)")
    print()
    print(f"{'speed km/h':>10}  {'poles (1/s)':<40}  stable")
    for entry in result["poles"]:
        text = ", ".join(f"{p['re']:.4f}{p['im']:+.4f}j" for p in entry["poles"])
        print(f"{entry['speed_kph']:>10g}  {text:<40}  {'yes' if entry['stable'] else 'no'}")
    if "plot" in result:
        print()
        print(f"plot written to {result['plot']}")
    return 0


def _run_tires(vehicle: Vehicle, args: argparse.Namespace) -> int:
    """``espsim analyze --tires``: the curves as JSON, or the figures as text."""
    from espsim.dbc.errors import ParameterError
    from espsim.plant.tire_analysis import tire_analysis

    try:
        result = tire_analysis(vehicle)
    except ValueError as exc:
        raise ParameterError("--tires", "", str(exc)) from None
    if args.plot is not None:
        from espsim.hil.report.tire_plots import plot_tires

        result["plot"] = str(plot_tires(vehicle, args.plot))
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"vehicle {vehicle.name}: tire {result['tir_file']} on mu {result['road_mu']:g}")
    for axle in ("front", "rear"):
        f = result["tire_figures"][axle]
        print(
            f"{axle:>5}: Fz {result['tires'][axle]['load_n']:.0f} N, "
            f"C_alpha/Fz {f['cornering_stiffness_per_load_per_rad']:.2f} /rad, "
            f"C_kappa/Fz {f['slip_stiffness_per_load']:.2f}; lateral peak mu "
            f"{f['peak_lateral_mu']:.3f} at {f['peak_slip_angle_deg']:.2f} deg, "
            f"longitudinal peak mu {f['peak_longitudinal_mu']:.3f} at slip "
            f"{f['peak_slip_ratio']:.3f}, locked/peak {f['locked_to_peak_ratio']:.2f}"
        )
    if "plot" in result:
        print(f"plot written to {result['plot']}")
    return 0
