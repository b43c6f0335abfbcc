"""Running a scenario: what to run, the lockstep run, the metrics of a run. Processes in
:mod:`espsim.hil.loop.processes`; the nodes are wired in :mod:`espsim.hil.loop.rig`."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from espsim.dbc.errors import ParameterError
from espsim.dbc.limits import MAX_LOCKSTEP_DURATION_S, MIN_RUN_DURATION_S
from espsim.hil.loop.rig import LockstepRig, Setup
from espsim.hil.report.recorder import open_log
from espsim.hil.report.trace import Trace, TruthTrace


@dataclass(frozen=True)
class RunConfig(Setup):
    """A :class:`~espsim.hil.loop.rig.Setup` and how to run it: for how long, into which log,
    on which lockstep bus, and how the user named its parts (for child processes)."""

    duration_s: float | None = None
    log_path: Path | None = None
    bus: str = "virtual"
    """Lockstep bus: python-can ``virtual`` or espsim's copy-free ``inproc``."""
    scenario_ref: str | None = None
    """How the user named the scenario, vehicle and calibration (a name or a file), for the
    child processes; the objects' names by default."""
    vehicle_ref: str | None = None
    calibration_ref: str | None = None
    ecu_command: tuple[str, ...] | None = None
    """Real time: the user's program as the ECU (:mod:`espsim.hil.loop.external`)."""
    ecu_wait_s: float | None = None
    """Real time, an external ECU: how long to wait for its first brake request (s)."""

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


def run_lockstep(cfg: RunConfig) -> RunResult:
    """Plant, ECU (unless ``esp`` is off) and a recorder in one process, stepped at 1 ms;
    at most :data:`~dbc.limits.MAX_LOCKSTEP_DURATION_S` of simulated time (the trace is kept
    in memory)."""
    if not MIN_RUN_DURATION_S <= cfg.duration <= MAX_LOCKSTEP_DURATION_S:
        raise ParameterError(
            "duration_s",
            "",
            f"{cfg.duration!r} is outside {MIN_RUN_DURATION_S:g}–{MAX_LOCKSTEP_DURATION_S:g} s "
            "of a lockstep run",
        )
    writer = open_log(cfg.log_path)
    try:
        with LockstepRig(cfg, bus=cfg.bus, writer=writer) as rig:
            start = time.perf_counter()
            rig.run(cfg.duration)
            wall = time.perf_counter() - start
    finally:
        if writer is not None:
            writer.stop()
    result = RunResult(
        "lockstep",
        rig.trace,
        rig.truth,
        rig.plant.summary(),
        rig.ecu.summary(),
        wall,
        rig.sim.t,
        ecu_cycle_times_s=list(rig.ecu.cycle_times_s),
    )
    result.evaluation = cfg.scenario.evaluate(rig.trace, rig.truth, cfg.vehicle)
    return result
