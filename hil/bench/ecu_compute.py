"""Benchmark (not a test): ECU 10 ms cycle compute time in the closed loop, per estimator.

Run ``python -m espsim.hil.bench.ecu_compute [--repeat K]``. Each repeat is a lockstep run of the
article car (μ 0.35) through a 180° sine with dwell from 22 m/s with the ESP on; the compute time of
every cycle (inputs, estimator, controller, allocation, encoding and sending) is pooled over
repeats.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
from typing import Any

from espsim.dbc import Codec
from espsim.ecu.calibration import Calibration, EstimatorKind, load_calibration
from espsim.ecu.esp import EspOutputs
from espsim.hil.loop.lockstep import LockstepRunner, virtual_buses
from espsim.hil.loop.rig import build_ecu, build_plant
from espsim.plant.driver import DriverInput, SineWithDwell
from espsim.plant.vehicle import load_vehicle


def calibration_for(kind: EstimatorKind) -> Calibration:
    """The article calibration with estimator ``kind``; the UKF models saturation itself, so
    it gets the full cornering stiffness (the KF keeps the low-μ secant stiffness, × 0.35)."""
    base = load_calibration("article")
    scale = 1.0 if kind == "ukf" else base.estimator.cornering_stiffness_scale
    estimator = dataclasses.replace(base.estimator, kind=kind, cornering_stiffness_scale=scale)
    return dataclasses.replace(base, estimator=estimator)


def run_once(kind: EstimatorKind, seconds: float = 6.0) -> dict[str, Any]:
    """One lockstep run: the cycles' compute times (s, a histogram), the run's wall time (s),
    and the side-slip estimation error against the plant's truth (rms and max, deg; max |β|,
    deg)."""
    import math

    cal = calibration_for(kind)
    codec = Codec()
    driver = DriverInput("swd", 22.0, seconds, SineWithDwell(180.0))
    with virtual_buses(2) as (plant_bus, ecu_bus):
        plant_side = build_plant(
            load_vehicle("article"), driver, plant_bus, codec, seed=1, truth=False
        )
        sim, plant = plant_side.sim, plant_side.node
        ecu = build_ecu(cal, ecu_bus, codec)
        errors: list[float] = []
        betas: list[float] = []

        def on_cycle(now: float, out: EspOutputs) -> None:  # side_slip_rad: the estimate
            errors.append(math.degrees(out.side_slip_rad - sim.state.side_slip))
            betas.append(abs(math.degrees(sim.state.side_slip)))

        ecu.on_cycle = on_cycle
        start = time.perf_counter()
        LockstepRunner([plant, ecu]).run(seconds)
        wall = time.perf_counter() - start
    return {
        "cycles_s": ecu.cycle_times,
        "wall_s": wall,
        "beta_error_rms_deg": math.sqrt(sum(e * e for e in errors) / len(errors)),
        "beta_error_max_deg": max(abs(e) for e in errors),
        "beta_max_deg": max(betas),
    }


def main(argv: list[str] | None = None) -> int:
    from espsim.ecu.task import CycleTimes
    from espsim.hil.bench.stats import histogram_stats

    parser = argparse.ArgumentParser(
        prog="python -m espsim.hil.bench.ecu_compute", description=__doc__
    )
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    print(f"ECU cycle compute time, article car, 180° sine with dwell, {args.repeat} runs of 6 s")
    print(
        f"{'estimator':<12} {'cycles':>7} {'median ms':>10} {'p99 ms':>8} {'max ms':>8} "
        f"{'lockstep x real time':>21}"
    )
    kinds: tuple[EstimatorKind, ...] = ("kf", "kf-filterpy", "ukf")
    errors = {}
    for kind in kinds:
        runs = [run_once(kind) for _ in range(args.repeat)]
        errors[kind] = runs[0]  # the runs are deterministic: the same error every time
        pooled = CycleTimes()
        for r in runs:
            pooled.merge(r["cycles_s"])
        times = histogram_stats(pooled, 1000.0)
        factor = statistics.median(6.0 / r["wall_s"] for r in runs)
        print(
            f"{kind:<12} {times['n']:>7} {times['median']:>10.3f} {times['p99']:>8.3f} "
            f"{times['max']:>8.3f} {factor:>21.1f}"
        )
    print()
    print("side-slip estimation error on the same runs (ESP on)")
    print(f"{'estimator':<12} {'rms deg':>8} {'max deg':>8} {'max |beta| deg':>15}")
    for kind, r in errors.items():
        print(
            f"{kind:<12} {r['beta_error_rms_deg']:>8.3f} {r['beta_error_max_deg']:>8.3f} "
            f"{r['beta_max_deg']:>15.2f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
