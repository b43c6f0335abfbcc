"""Running a scenario: what to run, the lockstep run, the metrics of a run. Processes in
:mod:`espsim.hil.loop.processes`; the nodes are wired in :mod:`espsim.hil.loop.rig`."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from espsim.dbc.errors import ParameterError
from espsim.dbc.limits import (
    MAX_LOCKSTEP_DURATION_S,
    MAX_TRACE_DURATION_S,
    MIN_RUN_DURATION_S,
)
from espsim.ecu.task import CycleTimes
from espsim.hil.loop.interrupt import RunInterrupted, StopSignals
from espsim.hil.loop.rig import LockstepRig, Setup
from espsim.hil.report.recorder import close_log, open_log
from espsim.hil.report.stream import StreamTrace
from espsim.hil.report.trace import Trace, TruthTrace

if TYPE_CHECKING:
    from espsim.hil.testing.faults import Fault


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
    faults: tuple[Fault, ...] = ()
    """Lockstep: faults of :mod:`espsim.hil.testing.faults` injected between the plant and
    the ECU (a gateway joins their two channels, as in the SIL fixture)."""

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
    trace: Trace | StreamTrace
    """The whole trace, or the bounded one of a streaming scenario (``soak``)."""
    truth: TruthTrace | None
    plant: dict[str, Any]
    ecu: dict[str, Any] | None
    wall_s: float
    simulated_s: float
    evaluation: dict[str, Any] = field(default_factory=dict)
    bus: dict[str, Any] | None = None
    """The bus server's counts (process runs on the built-in server)."""
    ecu_cycle_times: CycleTimes | None = None
    """The ECU cycles' measured compute times (lockstep runs; bounded, a histogram)."""
    interrupted: str | None = None
    """The signal that stopped the run early (``SIGTERM``, ...), None if none did."""
    error: str | None = None
    """What stopped the run or spoiled its output (the log could not be written), if so."""
    rss_mb: dict[str, dict[str, float]] | None = None
    """Real time: each process's RSS (``run``, ``bus``, ``plant``, ``ecu``) at the start and
    the end of the scenario and at most, MB, and its growth, % (:class:`~.procfs.RssWatch`)."""


def lockstep_limit(cfg: RunConfig) -> float:
    """s: the longest lockstep run of ``cfg``'s scenario: for a streaming one
    :data:`~dbc.limits.MAX_LOCKSTEP_DURATION_S`, for one that keeps its whole trace
    :data:`~dbc.limits.MAX_TRACE_DURATION_S`."""
    return MAX_LOCKSTEP_DURATION_S if cfg.scenario.kind.streaming else MAX_TRACE_DURATION_S


def check_lockstep_duration(cfg: RunConfig, where: str = "duration_s") -> None:
    """A lockstep duration outside its range is a :class:`ParameterError` (one line)."""
    limit = lockstep_limit(cfg)
    if MIN_RUN_DURATION_S <= cfg.duration <= limit:
        return
    why = (
        f"; {cfg.scenario.name!r} keeps its whole trace in memory (a soak scenario streams, "
        f"up to {MAX_LOCKSTEP_DURATION_S:g} s)"
        if limit < MAX_LOCKSTEP_DURATION_S and cfg.duration > limit
        else ""
    )
    raise ParameterError(
        where,
        "",
        f"{cfg.duration!r} is outside {MIN_RUN_DURATION_S:g}–{limit:g} s of a lockstep run{why}",
    )


def run_lockstep(cfg: RunConfig, signals: StopSignals | None = None) -> RunResult:
    """Plant, ECU (unless ``esp`` is off) and a recorder in one process, stepped at 1 ms; at
    most :func:`lockstep_limit` of simulated time. A streaming scenario (``soak``) runs in
    bounded memory (:func:`~espsim.hil.loop.streaming.run_streaming`).

    With ``signals`` (installed by the caller) a stop signal ends the run where it is; a log
    that cannot be written (a full disk) ends it at the next step. The result says which
    (:attr:`RunResult.interrupted`, :attr:`RunResult.error`)."""
    check_lockstep_duration(cfg)
    if cfg.scenario.kind.streaming:
        from espsim.hil.loop.streaming import run_streaming

        return run_streaming(cfg, signals)
    signals = signals or StopSignals()
    # virtual timestamps, headers from the virtual epoch: the same seed, the same bytes
    writer = open_log(cfg.log_path, lockstep=True, drop_channel=cfg.bus == "virtual")
    error = None
    try:
        with LockstepRig(cfg, bus=cfg.bus, writer=writer, **_fault_rules(cfg)) as rig:
            recorder = rig.recorder
            start = time.perf_counter()
            try:
                with signals.armed():
                    if writer is None or recorder is None:
                        rig.run(cfg.duration)
                    else:  # stop when the log cannot be written
                        failed = lambda _: recorder.write_error is not None  # noqa: E731
                        rig.runner.run(cfg.duration, until=failed)
            except RunInterrupted:
                pass  # signals.signum says which
            wall = time.perf_counter() - start
            if recorder is not None:
                error = recorder.write_error
    finally:
        error = close_log(writer) if error is None else error
    result = RunResult(
        "lockstep",
        rig.trace,
        rig.truth,
        rig.plant.summary(),
        rig.ecu.summary(),
        wall,
        rig.sim.t,
        ecu_cycle_times=rig.ecu.cycle_times,
        interrupted=signals.name,
        error=None if error is None else f"{cfg.log_path}: {error}",
    )
    result.evaluation = evaluate(cfg, result)
    return result


def _fault_rules(cfg: RunConfig) -> dict[str, Any]:
    """The rig's arguments for ``cfg.faults``: a codec, a gateway rule and a frame source."""
    if not cfg.faults:
        return {}
    from espsim.dbc import Codec
    from espsim.hil.testing.injector import FaultInjector

    codec = Codec()
    injector = FaultInjector(codec, seed=cfg.seed)
    for fault in cfg.faults:
        injector.add(fault)
    return {"codec": codec, "gateway_rules": [injector], "sources": [injector.tick]}


def evaluate(cfg: RunConfig, result: RunResult) -> dict[str, Any]:
    """The scenario's metrics of ``result``. A run stopped early (a signal, a write failure)
    may be too short to evaluate (no steering yet, no IMU frame): then it has none (and no
    verdict); a complete run that cannot be evaluated is an error."""
    trace = result.trace
    if isinstance(trace, StreamTrace):
        from espsim.hil.report.drift import drift_verdict

        return drift_verdict(trace, cfg.scenario.params)
    try:
        return cfg.scenario.evaluate(trace, result.truth, cfg.vehicle)
    except (ValueError, IndexError, ZeroDivisionError):
        if result.interrupted is None and result.error is None:
            raise
        return {}
