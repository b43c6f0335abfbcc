"""Lockstep runs are deterministic to the byte (issue 20): the ECU's monitor reports virtual
compute time, every log format is written without the wall clock, compute times are bounded."""

from __future__ import annotations

import math
import random
from pathlib import Path

import can
import pytest

from espsim.dbc import Codec
from espsim.ecu.calibration import load_calibration
from espsim.ecu.node import EcuNode
from espsim.ecu.task import HISTOGRAM_BINS, CycleTimes
from espsim.hil.loop.lockstep import LOCKSTEP_CYCLE_COST_S, LockstepRunner, virtual_buses
from espsim.hil.loop.rig import resolve
from espsim.hil.loop.run import RunConfig, run_lockstep
from espsim.hil.report.metrics import metrics
from espsim.hil.testing.faults import Drop, Fault, Noise

DURATION_S = 0.5  # ESP_Monitor every 100 ms: five frames or more
FORMATS = ["log", "asc", "blf", "csv", "trc", "txt", "db", "log.gz", "asc.gz", "blf.gz", "mf4"]
MONITOR_ID = 0x1A8


def _config(
    log: Path, seed: int = 0, bus: str = "inproc", faults: tuple[Fault, ...] = ()
) -> RunConfig:
    setup = resolve("sine-with-dwell", "sedan")
    return RunConfig(
        setup.scenario,
        setup.vehicle,
        setup.calibration,
        seed=seed,
        duration_s=DURATION_S,
        log_path=log,
        bus=bus,
        faults=faults,
    )


def _run(log: Path, seed: int = 0, bus: str = "inproc", faults: tuple[Fault, ...] = ()) -> bytes:
    run_lockstep(_config(log, seed, bus, faults))
    return log.read_bytes()


@pytest.mark.parametrize("fmt", FORMATS)
def test_the_same_seed_gives_the_same_log_to_the_byte(tmp_path: Path, fmt: str) -> None:
    if fmt == "mf4":
        pytest.importorskip("asammdf")
    log = tmp_path / f"run.{fmt}"
    first = _run(log)
    second = _run(log)  # the same path: a TRC header names its file
    other = _run(tmp_path / "other" / f"run.{fmt}", seed=1)
    assert first == second
    assert first != other  # sensor noise of another seed
    if fmt == "txt":  # python-can's Printer: no reader
        return
    frames = list(can.LogReader(str(log)))
    assert frames[0].timestamp == 0.0  # virtual time
    assert sum(f.arbitration_id == MONITOR_ID for f in frames) >= 5


def test_runs_on_the_virtual_bus_give_the_same_log(tmp_path: Path) -> None:
    """python-can's virtual bus names each run's channel uniquely: the log leaves it out."""
    first = _run(tmp_path / "a.log", bus="virtual")
    assert first == _run(tmp_path / "b.log", bus="virtual")
    assert first == _run(tmp_path / "c.log", bus="inproc")


@pytest.mark.parametrize("bus", ["inproc", "virtual"])
def test_runs_with_faults_through_the_gateway_give_the_same_log(tmp_path: Path, bus: str) -> None:
    faults = (
        Noise(message="IMU_YawRateAccel", signal="IMU_YawRate", std=0.5, start_s=0.1),
        Drop(message="WSS_WheelSpeeds", start_s=0.2, duration_s=0.1),
    )
    first = _run(tmp_path / "a.asc", bus=bus, faults=faults)
    assert first == _run(tmp_path / "b.asc", bus=bus, faults=faults)
    assert first != _run(tmp_path / "c.asc", bus=bus)


def test_asc_headers_are_dated_from_the_virtual_epoch(tmp_path: Path) -> None:
    _run(tmp_path / "run.asc")
    head = (tmp_path / "run.asc").read_text().splitlines()[:4]
    assert head[0] == "date Thu Jan 01 00:00:00.0 1970"
    assert head[3] == "Begin Triggerblock Thu Jan 01 00:00:00.0 1970"


def test_the_monitor_reports_virtual_time_and_the_report_the_wall_clock(tmp_path: Path) -> None:
    cfg = _config(tmp_path / "run.log")
    result = run_lockstep(cfg)
    rx = Codec().receiver()
    seen = 0
    for msg in can.LogReader(str(tmp_path / "run.log")):
        rx.receive(msg, msg.timestamp)
        if msg.arbitration_id == MONITOR_ID:
            seen += 1
            values = rx["ESP_Monitor"].values
            assert values["ESPMon_CycleTimeMax"] == LOCKSTEP_CYCLE_COST_S * 1000
            assert values["ESPMon_CycleTimeLast"] == LOCKSTEP_CYCLE_COST_S * 1000
            assert values["ESPMon_OverrunCount"] == 0
    assert seen >= 5
    ecu = metrics(cfg, result)["ecu"]
    assert ecu["deadline_overruns"] == 0  # virtual: whatever the machine's load
    assert ecu["cycle_ms"] is not None and ecu["cycle_ms"]["max"] is not None
    assert ecu["cycle_ms"]["max"] > 0  # measured
    assert ecu.get("wall_overruns", -1) >= 0
    assert result.ecu_cycle_times is not None
    assert result.ecu_cycle_times.count == result.ecu["cycles"]


def test_a_modelled_cost_above_the_period_is_a_deterministic_overrun() -> None:
    with virtual_buses(1) as (bus,):
        ecu = EcuNode(bus, Codec(), load_calibration("sedan"))
        ecu.virtual_cost_s = 0.012  # 12 ms of a 10 ms task
        LockstepRunner([ecu]).run(0.1)
        assert ecu.virtual_cost_s == 0.012  # the runner keeps a cost given
        assert ecu.overruns == ecu.cycles == 11
        assert ecu.monitor_values()["ESPMon_CycleTimeLast"] == pytest.approx(12.0)


def test_a_task_outside_lockstep_reports_its_measured_time() -> None:
    with virtual_buses(1) as (bus,):
        ecu = EcuNode(bus, Codec(), load_calibration("sedan"))
        for k in range(11):
            ecu.poll(k * 0.001)
        assert ecu.virtual_cost_s is None
        assert ecu.monitor_values()["ESPMon_CycleTimeLast"] == ecu.cycle_times.last_s * 1000 > 0


def _exact(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def test_cycle_times_keep_the_summary_within_one_percent_in_bounded_memory() -> None:
    rng = random.Random(20)
    values = [rng.lognormvariate(math.log(2e-4), 0.8) for _ in range(50_000)]
    values += [0.0, 3e-8, 0.025, 12.0, math.inf]  # below, at and beyond the ends
    times = CycleTimes()
    for v in values:
        times.add(v)
    assert len(times.bins) == HISTOGRAM_BINS  # the same whatever the count
    assert times.count == len(values)
    assert times.max_s == math.inf and times.min_s == 0.0 and times.last_s == math.inf
    for q in (0.0, 0.01, 0.5, 0.9, 0.99, 0.999):
        got, want = times.quantile(q), _exact(values, q)
        assert got == pytest.approx(want, rel=0.01), q
    assert times.quantile(1.0) == math.inf
    summary = times.summary_ms()
    assert set(summary) == {"median", "p99", "max"}
    assert CycleTimes().summary_ms() == {"median": None, "p99": None, "max": None}


def test_cycle_times_merge_as_if_added_together() -> None:
    rng = random.Random(3)
    a, b, both = CycleTimes(), CycleTimes(), CycleTimes()
    for i in range(2000):
        v = rng.uniform(1e-5, 1e-3)
        (a if i % 3 else b).add(v)
        both.add(v)
    a.merge(b)
    assert a.bins == both.bins
    assert (a.count, a.min_s, a.max_s) == (both.count, both.min_s, both.max_s)
    assert a.total_s == pytest.approx(both.total_s)
    assert a.summary_ms() == both.summary_ms()
