"""The report of ``espsim bench`` (``--json`` prints it) as typed dictionaries: one per
benchmark, keys in the order they are printed. Times are in ms where a key says ``_ms``,
real-time factors are simulated seconds per wall second."""

from __future__ import annotations

from typing import TypedDict, final

from espsim.hil.bench.stats import Stats


class PurePythonLockstep(TypedDict):
    """The lockstep figures of a child process running espsim's sources."""

    real_time_factor_inproc: Stats
    ecu_cycle_ms: Stats
    breakdown_s_per_simulated_s: dict[str, float]


class CompiledComparison(TypedDict, total=False):
    """Only in a compiled build: the same loop in pure Python, run in a child process."""

    real_time_factor_inproc_pure_python: Stats
    compiled_speedup: float
    ecu_cycle_ms_pure_python: Stats


class _LockstepFigures(TypedDict):
    real_time_factor_inproc: Stats
    real_time_factor_virtual: Stats
    real_time_factor_inproc_with_setup_and_evaluation: Stats
    real_time_factor_inproc_filterpy_kf: Stats
    real_time_factor_direct_calls: Stats
    bus_cost_ratio: float
    ecu_cycle_ms: Stats
    ecu_cycle_ms_filterpy_kf: Stats
    breakdown_s_per_simulated_s: dict[str, float]
    breakdown_build: str


class LockstepReport(_LockstepFigures, CompiledComparison):
    """Lockstep real-time factors over repeated runs, ECU cycle compute time (ms) and the time
    per simulated second spent in plant, ECU, codec and bus (s/s)."""


class TimerFloor(TypedDict):
    """How late a bare sleep of ``sleep_ms`` woke up during the runs (ms)."""

    sleep_ms: float
    lateness_ms: Stats
    lateness_p99_per_run_ms: list[float | None]


class _FloorFigures(TypedDict, total=False):
    """The timer floor beside the runs (missing in reports recorded before it was measured)."""

    timer_floor: TimerFloor
    transmit_jitter_p99_above_floor_ms: dict[str, float | None]


class _RunFigures(TypedDict):
    runs: int
    seconds_per_run: float
    reaction_latency_ms: Stats
    reaction_latency_p99_per_run_ms: list[float | None]
    transmit_jitter_ms: dict[str, Stats]
    transmit_jitter_p99_worst_ms: float | None
    transmit_jitter_p99_worst_per_run_ms: list[float]
    frames_lost: dict[str, int]
    ecu_cycle_ms: list[dict[str, float | None]]
    deadline_overruns: int
    real_time_factor: list[float]


@final
class ProcessesReport(_RunFigures, _FloorFigures):
    """``espsim run`` in real time over the bus server, pooled over the runs and per run; the
    timer floor during the runs and each message's jitter p99 above the floor's p99."""


@final
class ProcessesError(TypedDict):
    """A run that failed: the last line of its standard error."""

    error: list[str]


class MedianP99(TypedDict):
    median: float
    p99: float


class OfferedLoad(TypedDict):
    """Two client processes through the bus server at one offered rate (frames/s)."""

    offered_frames_per_s: float | str
    sent: int
    received: int
    lost: int
    frames_per_s: float | None
    latency_ms: MedianP99
    partial_reads: int


class VirtualBaseline(TypedDict):
    """python-can's virtual bus, two threads of one process."""

    frames_per_s: float
    latency_ms_median: float
    latency_ms_p99: float


class BusServerReport(TypedDict):
    bus_server_2_clients: list[OfferedLoad]
    python_can_virtual_baseline: VirtualBaseline


class LossReport(TypedDict):
    """4 500 frames/s through the bus server for ``seconds``."""

    seconds: float
    sent: int
    received: int
    lost: int
    latency_ms_p99: float
    partial_reads: int


class TargetRow(TypedDict):
    """One figure against its target; ``met`` is None when the figure was not measured."""

    figure: str
    measured: float | None
    unit: str
    target: str
    met: bool | None


class Measurements(TypedDict):
    """Everything measured; the build is :func:`espsim.dbc.pure_python.build_info`."""

    quick: bool
    ecu: str
    """The ECU algorithm of the lockstep and process runs (``espsim bench --ecu``)."""
    build: dict[str, object]
    lockstep: LockstepReport
    processes: ProcessesReport | ProcessesError
    bus_server: BusServerReport
    loss_at_4500_fps: LossReport


class BenchReport(Measurements):
    """The measurements and each target's verdict."""

    targets: list[TargetRow]
