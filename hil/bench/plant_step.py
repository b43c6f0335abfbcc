"""Benchmark (not a test): microseconds per 1 ms plant step for each model.

Run ``python -m espsim.hil.bench.plant_step [--vehicle NAME] [--steps N] [--repeat K]``. Each model
drives a 200° sine with dwell from 80 km/h; the figure is the median over K repeats (min and max
shown).
"""

from __future__ import annotations

import argparse
import statistics
import time

from espsim.dbc.units import KPH_PER_MPS
from espsim.plant.driver import SineWithDwell
from espsim.plant.models import MODELS, Inputs, make_model
from espsim.plant.vehicle import load_vehicle


def measure(model_name: str, vehicle_name: str, steps: int) -> float:
    """µs per step for one run of ``steps`` steps."""
    vehicle = load_vehicle(vehicle_name)
    model = make_model(model_name, vehicle)
    steer = SineWithDwell(200.0, start_s=0.1)
    ratio = vehicle.body.steering_ratio
    inputs = [
        Inputs(steer_rad=steer(k * 0.001) / ratio * 0.017453292519943295) for k in range(steps)
    ]
    state = model.initial_state(80 / KPH_PER_MPS)
    start = time.perf_counter()
    for u in inputs:
        state = model.step(state, u, 0.001)
    return (time.perf_counter() - start) / steps * 1e6


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m espsim.hil.bench.plant_step", description=__doc__
    )
    parser.add_argument("--vehicle", default="article")
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args(argv)
    print(f"vehicle {args.vehicle}, {args.steps} steps of 1 ms, {args.repeat} repeats")
    print(f"{'model':<12} {'median us/step':>15} {'min':>8} {'max':>8}")
    for name in MODELS:
        runs = [measure(name, args.vehicle, args.steps) for _ in range(args.repeat)]
        print(f"{name:<12} {statistics.median(runs):>15.2f} {min(runs):>8.2f} {max(runs):>8.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
