"""The metrics of a run, as ``espsim run --json`` prints them and the JSON file holds them."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, TypedDict, cast

if TYPE_CHECKING:
    from espsim.hil.loop.run import RunConfig, RunResult


class _FrameCounts(TypedDict):
    sent: int
    received: int
    lost: int
    missing: int


class FrameCounts(_FrameCounts, total=False):
    """One message's frames: sent by its node, received (accepted) by the recorder, lost
    (counter gaps seen), rejected (bad CRC, counter, length ...: only for a message the
    recorder saw), missing (sent − received, never below 0)."""

    rejected: int


class CycleStats(TypedDict):
    """The ECU task's compute time per cycle, ms."""

    median: float | None
    p99: float | None
    max: float | None


class _EcuReport(TypedDict):
    deadline_overruns: int | None
    cycle_ms: CycleStats | None
    dtcs: list[dict[str, Any]]
    fault: str | None


class EcuReport(_EcuReport, total=False):
    """The ECU's timing, DTCs and fault; with an espsim ECU also the cycles that never ran (a
    stalled process: ``missed_cycles``), the longest time between two cycle starts (ms) and the
    cycles whose measured compute time exceeded the period (``wall_overruns``). ``cycle_ms`` is
    the measured (wall-clock) compute time; in lockstep ``ESP_Monitor`` and
    ``deadline_overruns`` are in virtual time, so the measured cost is only here."""

    missed_cycles: int
    longest_gap_ms: float
    wall_overruns: int


class _RunReport(TypedDict):
    scenario: str
    maneuver: str
    mode: str
    """``lockstep`` or ``realtime``."""
    vehicle: str
    mu: float
    calibration: str
    ecu_algorithm: str
    """The ECU under test: ``espsim``, ``pd``, a plug-in's name or ``external``."""
    esp: bool
    seed: int
    metrics: dict[str, Any]
    """The scenario's evaluation (its own keys; non-finite values are null)."""
    verdict: str | None
    frames: dict[str, FrameCounts]
    ecu: EcuReport
    hcu_releases: list[Any]
    bus: dict[str, Any] | None
    wall_time_s: float
    simulated_time_s: float
    real_time_factor: float | None


class RunReport(_RunReport, total=False):
    """A run's report; ``espsim run`` adds where it wrote its files; with authentication on
    the HCU's and EMS's verdicts per secured message (``authentication``)."""

    authentication: dict[str, dict[str, int]]
    log: str
    report: str
    metrics_file: str
    interrupted: str
    """The signal that stopped the run early (``SIGTERM``, ...)."""
    error: str
    """What failed: the log or the report could not be written (a full disk, ...)."""
    rss_mb: dict[str, dict[str, float]]
    """Real time: per process (``run``, ``bus``, ``plant``, ``ecu``) its RSS at the start
    and the end of the scenario and at most (MB) and ``growth_pct`` (end against start)."""


def metrics(cfg: RunConfig, result: RunResult) -> RunReport:
    """The JSON metrics of a run."""
    counts = result.trace.counts()
    sent: dict[str, int] = dict(result.plant.get("sent", {}))
    if result.ecu:
        sent.update(result.ecu.get("sent", {}))
    frames: dict[str, FrameCounts] = {}
    for name in sorted(set(sent) | {n for n, c in counts.items() if c["received"]}):
        entry: dict[str, int] = {
            "sent": sent.get(name, 0),
            **counts.get(name, {"received": 0, "lost": 0}),
        }
        entry["missing"] = max(0, entry["sent"] - entry["received"])
        frames[name] = cast(FrameCounts, entry)
    ecu = result.ecu or {}
    ecu_report: EcuReport = {
        "deadline_overruns": ecu.get("deadline_overruns"),
        "cycle_ms": ecu.get("cycle_ms"),
        "dtcs": ecu.get("dtcs", []),
        "fault": ecu.get("fault"),
    }
    if "missed_cycles" in ecu:
        ecu_report["missed_cycles"] = ecu["missed_cycles"]
        ecu_report["longest_gap_ms"] = ecu["longest_gap_ms"]
    if "wall_overruns" in ecu:
        ecu_report["wall_overruns"] = ecu["wall_overruns"]
    evaluation = dict(result.evaluation)
    verdict = evaluation.pop("verdict", None)
    report: RunReport = {
        "scenario": cfg.scenario.name,
        "maneuver": cfg.scenario.maneuver,
        "mode": result.mode,
        "vehicle": cfg.vehicle.name,
        "mu": cfg.vehicle.road.mu if cfg.scenario.mu is None else cfg.scenario.mu,
        "calibration": cfg.calibration.name,
        "ecu_algorithm": cfg.ecu_name if cfg.ecu_fmu is None else cfg.ecu_fmu.label,
        "esp": cfg.esp,
        "seed": cfg.seed,
        "metrics": _finite(evaluation),
        "verdict": verdict,
        "frames": frames,
        "ecu": ecu_report,
        "hcu_releases": result.plant.get("hcu_releases", []),
        "bus": result.bus,
        "wall_time_s": result.wall_s,
        "simulated_time_s": result.simulated_s,
        "real_time_factor": result.simulated_s / result.wall_s if result.wall_s > 0 else None,
    }
    if result.rss_mb is not None:  # real time only: lockstep reports (and digests) stay
        report["rss_mb"] = result.rss_mb
    if "authentication" in result.plant:  # only with authentication on: other digests stay
        report["authentication"] = result.plant["authentication"]
    return report


def _finite(values: dict[str, Any]) -> dict[str, Any]:
    """JSON has no inf/NaN: they become null."""
    return {
        k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in values.items()
    }
