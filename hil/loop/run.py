"""Running a scenario: the nodes, the recorder, the metrics. Lockstep here; processes in
:mod:`espsim.hil.loop.processes`."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can

from espsim.dbc import Codec
from espsim.dbc.errors import EspsimError
from espsim.ecu.calibration import Calibration
from espsim.ecu.node import EcuNode
from espsim.hil.loop.lockstep import LockstepRunner, virtual_buses
from espsim.hil.report.trace import Trace, TruthTrace
from espsim.hil.scenarios.scenario import Scenario
from espsim.plant.node import PlantNode
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import Vehicle


class LogFormatError(EspsimError, ValueError):
    """No python-can writer for the log file's extension (or its library is missing)."""


@dataclass(frozen=True)
class RunConfig:
    scenario: Scenario
    vehicle: Vehicle
    calibration: Calibration
    esp: bool = True
    seed: int = 0
    duration_s: float | None = None
    log_path: Path | None = None
    bus: str = "virtual"
    """Lockstep bus: python-can ``virtual`` or espsim's copy-free ``inproc``."""
    scenario_ref: str | None = None
    """How the user named the scenario, vehicle and calibration (a name or a file), for the
    child processes; the objects' names by default."""
    vehicle_ref: str | None = None
    calibration_ref: str | None = None

    @property
    def duration(self) -> float:
        return self.duration_s if self.duration_s is not None else self.scenario.duration_s

    @property
    def scenario_source(self) -> str:
        return self.scenario_ref or str(self.scenario.path)

    @property
    def vehicle_source(self) -> str:
        return self.vehicle_ref or self.vehicle.name

    @property
    def calibration_source(self) -> str:
        return self.calibration_ref or self.calibration.name


@dataclass
class RunResult:
    mode: str
    trace: Trace
    truth: TruthTrace | None
    plant: dict[str, Any]
    ecu: dict[str, Any] | None
    wall_s: float
    simulated_s: float
    evaluation: dict[str, Any] = field(default_factory=dict)
    bus: dict[str, Any] | None = None
    """The bus server's counts (process runs on the built-in server)."""
    ecu_cycle_times_s: list[float] = field(default_factory=list)
    """Every ECU cycle's compute time (lockstep runs)."""


class Recorder:
    """A bus listener: decodes into a :class:`Trace` and writes a python-can log."""

    def __init__(self, bus: can.BusABC, trace: Trace, writer: can.Listener | None = None) -> None:
        self.bus = bus
        self.trace = trace
        self.writer = writer

    def poll(self, now: float) -> None:
        while (msg := self.bus.recv(timeout=0.0)) is not None:
            self.take(msg, now)

    def take(self, msg: can.Message, now: float | None = None) -> None:
        """Record ``msg``, at ``now`` (its arrival) or else at its own timestamp."""
        self.trace.on_frame(msg, msg.timestamp if now is None else now)
        if self.writer is not None:
            self.writer.on_message_received(msg)

    def record_until(
        self,
        stop: threading.Event,
        lock: threading.Lock | None = None,
        clock: Callable[[], float] | None = None,
    ) -> None:
        """A recording thread's loop: take every frame until ``stop``. ``clock`` (s) re-times
        each frame as it arrives; ``lock`` is held while it is recorded."""
        recv = self.bus.recv
        while not stop.is_set():
            msg = recv(timeout=0.05)
            if msg is None:
                continue
            if clock is not None:
                msg.timestamp = clock()
            if lock is None:
                self.take(msg)
            else:
                with lock:
                    self.take(msg)


def open_log(path: Path | None) -> can.Listener | None:
    """A python-can writer chosen by extension (.log = candump -L, .asc, .blf, .mf4, ...)."""
    if path is None:
        return None
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        return can.Logger(str(path))
    except NotImplementedError as exc:  # e.g. .mf4 without asammdf
        raise LogFormatError(f"{path}: {exc} (pip install 'espsim[mf4]')") from None
    except ValueError as exc:  # an extension python-can has no writer for
        raise LogFormatError(f"{path}: {exc}") from None


def run_lockstep(cfg: RunConfig) -> RunResult:
    """Plant, ECU (unless ``esp`` is off) and a recorder in one process, stepped at 1 ms."""
    codec = Codec()
    driver = cfg.scenario.driver(cfg.vehicle)
    sim = PlantSimulation(cfg.vehicle, driver)
    truth = TruthTrace()
    sim.on_step = lambda t, s, u: truth.record(t, s, u, sim.steering_wheel_deg())
    writer = open_log(cfg.log_path)
    trace = Trace(codec)
    try:
        with virtual_buses(3, kind=cfg.bus) as (plant_bus, ecu_bus, probe):
            plant = PlantNode(plant_bus, codec, sim, seed=cfg.seed)
            ecu = EcuNode(ecu_bus, codec, cfg.calibration, enabled=cfg.esp)
            recorder = Recorder(probe, trace, writer)
            start = time.perf_counter()
            LockstepRunner([plant, ecu, recorder]).run(cfg.duration)
            wall = time.perf_counter() - start
    finally:
        if writer is not None:
            writer.stop()
    result = RunResult(
        "lockstep",
        trace,
        truth,
        plant.summary(),
        ecu.summary(),
        wall,
        sim.t,
        ecu_cycle_times_s=list(ecu.cycle_times_s),
    )
    result.evaluation = cfg.scenario.evaluate(trace, truth, cfg.vehicle)
    return result


def metrics(cfg: RunConfig, result: RunResult) -> dict[str, Any]:
    """The JSON metrics of a run."""
    counts = result.trace.counts()
    sent: dict[str, int] = dict(result.plant.get("sent", {}))
    if result.ecu:
        sent.update(result.ecu.get("sent", {}))
    frames = {
        name: {"sent": sent.get(name, 0), **counts.get(name, {"received": 0, "lost": 0})}
        for name in sorted(set(sent) | {n for n, c in counts.items() if c["received"]})
    }
    for entry in frames.values():
        entry["missing"] = max(0, entry["sent"] - entry["received"])
    ecu = result.ecu or {}
    evaluation = dict(result.evaluation)
    verdict = evaluation.pop("verdict", None)
    return {
        "scenario": cfg.scenario.name,
        "maneuver": cfg.scenario.maneuver,
        "mode": result.mode,
        "vehicle": cfg.vehicle.name,
        "mu": cfg.vehicle.road.mu if cfg.scenario.mu is None else cfg.scenario.mu,
        "calibration": cfg.calibration.name,
        "esp": cfg.esp,
        "seed": cfg.seed,
        "metrics": _finite(evaluation),
        "verdict": verdict,
        "frames": frames,
        "ecu": {
            "deadline_overruns": ecu.get("deadline_overruns"),
            "cycle_ms": ecu.get("cycle_ms"),
            "dtcs": ecu.get("dtcs", []),
            "fault": ecu.get("fault"),
        },
        "hcu_releases": result.plant.get("hcu_releases", []),
        "bus": result.bus,
        "wall_time_s": result.wall_s,
        "simulated_time_s": result.simulated_s,
        "real_time_factor": result.simulated_s / result.wall_s if result.wall_s > 0 else None,
    }


def _finite(values: dict[str, Any]) -> dict[str, Any]:
    """JSON has no inf/NaN: they become null."""
    return {
        k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in values.items()
    }
