"""Lockstep benchmarks: real-time factor (in-process and virtual bus, filterpy's Kalman filter,
with set-up and evaluation, direct calls without CAN), ECU cycle compute time, the breakdown per
simulated second, and the pure-Python loop beside a compiled build.

The plant+ECU wiring of the benchmarks is here: :func:`direct_loop` (plant and ESP function
called directly) and :func:`_lockstep_runs` (``run_lockstep`` repeated)."""

from __future__ import annotations

import dataclasses
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

from espsim.dbc import Codec
from espsim.dbc.pure_python import ENVIRONMENT_VARIABLE, build_info
from espsim.ecu.calibration import load_calibration
from espsim.ecu.esp import EspFunction, EspInputs, InputHealth
from espsim.ecu.task import CycleTimes
from espsim.hil.bench.report import CompiledComparison, LockstepReport, PurePythonLockstep
from espsim.hil.bench.stats import Stats, histogram_stats, stats
from espsim.hil.loop.lockstep import virtual_buses
from espsim.hil.loop.processes import ESPSIM_COMMAND
from espsim.hil.loop.rig import DEFAULT_ECU
from espsim.hil.loop.run import RunConfig, run_lockstep
from espsim.hil.scenarios.scenario import load_scenario
from espsim.plant.node import PlantNode
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import load_vehicle


def _swd_config(bus: str, ecu: str = DEFAULT_ECU) -> RunConfig:
    return RunConfig(
        load_scenario("sine-with-dwell"),
        load_vehicle("sedan"),
        load_calibration("sedan"),
        bus=bus,
        ecu=ecu,
    )


def breakdown(bus: str = "inproc") -> dict[str, float]:
    """Seconds per simulated second in plant physics, ECU algorithm, codec and bus."""
    from espsim.dbc.receive import Receiver
    from espsim.dbc.transmit import Transmitter

    totals = dict.fromkeys(("plant", "ecu", "codec_encode", "codec_receive", "total"), 0.0)
    cfg = _swd_config(bus)
    patches = [
        (PlantSimulation, "step", "plant"),
        (EspFunction, "step", "ecu"),
        (Transmitter, "encode", "codec_encode"),
        (Receiver, "receive", "codec_receive"),
    ]
    originals = [(cls, name, getattr(cls, name)) for cls, name, _ in patches]
    try:
        for cls, name, key in patches:
            original = getattr(cls, name)

            def make(original: Callable[..., Any], key: str) -> Callable[..., Any]:
                def wrapper(*args: Any, **kwargs: Any) -> Any:
                    start = time.perf_counter()
                    try:
                        return original(*args, **kwargs)
                    finally:
                        totals[key] += time.perf_counter() - start

                return wrapper

            setattr(cls, name, make(original, key))
        result = run_lockstep(cfg)
    finally:
        for cls, name, original in originals:
            setattr(cls, name, original)
    totals["total"] = result.wall_s
    totals["bus_and_rest"] = totals["total"] - sum(
        totals[k] for k in ("plant", "ecu", "codec_encode", "codec_receive")
    )
    return {k: v / result.simulated_s for k, v in totals.items()}


def direct_loop(seconds: float = 6.0) -> float:
    """Real-time factor of plant + ESP function called directly: no codec, no bus."""
    vehicle = load_vehicle("sedan")
    cal = load_calibration("sedan")
    sim = PlantSimulation(vehicle, load_scenario("sine-with-dwell").driver(vehicle))
    esp = EspFunction(cal)
    with virtual_buses(1, kind="inproc") as (bus,):
        sensors = PlantNode(bus, Codec(), sim, seed=0)  # its sensor models, not its bus
    health = InputHealth(0.0, 0.03)
    start = time.perf_counter()
    for k in range(round(seconds / 0.01)):
        now = k * 0.01
        sim.advance_to(now)
        sas = sensors.frame_values("SAS_SteeringAngle", now)
        imu = sensors.frame_values("IMU_YawRateAccel", now)
        wss = sensors.frame_values("WSS_WheelSpeeds", now)
        hcu = sensors.frame_values("HCU_BrakePressure", now)
        out = esp.step(
            now,
            EspInputs(
                sas["SAS_SteeringWheelAngle"],
                sas["SAS_SteeringWheelSpeed"],
                imu["IMU_YawRate"],
                imu["IMU_LatAccel"],
                imu["IMU_LongAccel"],
                tuple(wss[f"WSS_Speed{w}"] for w in ("FL", "FR", "RL", "RR")),  # type: ignore[arg-type]
                tuple(hcu[f"HCU_Pressure{w}"] for w in ("FL", "FR", "RL", "RR")),  # type: ignore[arg-type]
                health,
                health,
                health,
                health,
                hcu["HCU_MasterCylinderPressure"],
            ),
        )
        sim.request(now, out.controlled, out.targets_bar)
    return seconds / (time.perf_counter() - start)


def _lockstep_runs(cfg: RunConfig, repeats: int) -> tuple[list[float], list[float], CycleTimes]:
    """``repeats`` lockstep runs after one warm-up run: real-time factors of the loop, factors
    with set-up and evaluation, and the ECU cycles' compute times (s, pooled). (A process's
    first run is ≈ 25 % slower: caches, first calls; it is what ``espsim run --lockstep``
    reports.)"""
    run_lockstep(cfg)
    factors, end_to_end, cycles = [], [], CycleTimes()
    for _ in range(repeats):
        start = time.perf_counter()
        result = run_lockstep(cfg)
        total = time.perf_counter() - start
        factors.append(result.simulated_s / result.wall_s)
        end_to_end.append(result.simulated_s / total)
        if result.ecu_cycle_times is not None:
            cycles.merge(result.ecu_cycle_times)
    return factors, end_to_end, cycles


def lockstep(repeats: int, ecu: str = DEFAULT_ECU) -> LockstepReport:
    """``repeats`` runs of each lockstep variant (after a warm-up run each), in this order: the
    in-process bus, python-can's virtual bus, filterpy's Kalman filter, direct calls; in a
    compiled build the pure-Python loop in a child process, else the breakdown here. ``ecu``
    (a plug-in name) runs in the first three; the direct calls and the breakdown are espsim's."""
    factors, end_to_end, cycles = _lockstep_runs(_swd_config("inproc", ecu), repeats)
    virtual = stats(_lockstep_runs(_swd_config("virtual", ecu), repeats)[0])
    cfg = _swd_config("inproc", ecu)
    estimator = dataclasses.replace(cfg.calibration.estimator, kind="kf-filterpy")
    cfg = dataclasses.replace(
        cfg, calibration=dataclasses.replace(cfg.calibration, estimator=estimator)
    )
    filterpy_factors, _, filterpy_cycles = _lockstep_runs(cfg, repeats)
    direct = [direct_loop() for _ in range(repeats)]
    inproc = stats(factors)
    compiled: CompiledComparison = {}
    if build_info()["compiled"]:
        # compiled methods call each other directly: they can be timed only as sources
        pure: PurePythonLockstep = _in_pure_python(f"pure_python_lockstep({repeats})")
        compiled = {
            "real_time_factor_inproc_pure_python": pure["real_time_factor_inproc"],
            "compiled_speedup": _median(inproc) / _median(pure["real_time_factor_inproc"]),
            "ecu_cycle_ms_pure_python": pure["ecu_cycle_ms"],
        }
        time_split = pure["breakdown_s_per_simulated_s"]
        split_build = "pure Python (the compiled loop cannot be timed method by method)"
    else:
        time_split = breakdown()
        split_build = "pure Python"
    return {
        "real_time_factor_inproc": inproc,
        "real_time_factor_virtual": virtual,
        "real_time_factor_inproc_with_setup_and_evaluation": stats(end_to_end),
        "real_time_factor_inproc_filterpy_kf": stats(filterpy_factors),
        "real_time_factor_direct_calls": stats(direct),
        "bus_cost_ratio": statistics.median(direct) / _median(inproc),
        "ecu_cycle_ms": histogram_stats(cycles, 1000.0),
        "ecu_cycle_ms_filterpy_kf": histogram_stats(filterpy_cycles, 1000.0),
        **compiled,
        "breakdown_s_per_simulated_s": time_split,
        "breakdown_build": split_build,
    }


def _median(s: Stats) -> float:
    """The median of statistics over at least one value."""
    assert s["median"] is not None, "no values"
    return s["median"]


def pure_python_lockstep(repeats: int) -> PurePythonLockstep:
    """The lockstep factor, ECU cycle times and breakdown of this process's build."""
    factors, _, cycles = _lockstep_runs(_swd_config("inproc"), repeats)
    return {
        "real_time_factor_inproc": stats(factors),
        "ecu_cycle_ms": histogram_stats(cycles, 1000.0),
        "breakdown_s_per_simulated_s": breakdown(),
    }


def _in_pure_python(call: str) -> Any:
    """``<call>`` of this module evaluated in a child process that imports espsim's sources."""
    env = {**os.environ, ENVIRONMENT_VARIABLE: "1"}
    code = f"import json; from espsim.hil.bench import lockstep; print(json.dumps(lockstep.{call}))"
    result = subprocess.run(
        [sys.executable, *ESPSIM_COMMAND[1:-2], "-c", code],
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    if result.returncode != 0:
        raise RuntimeError(f"pure-Python benchmark {call} failed: {result.stderr.strip()}")
    return json.loads(result.stdout.strip().splitlines()[-1])
