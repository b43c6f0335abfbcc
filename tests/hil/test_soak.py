"""Long runs (issue 20): the bounded envelope and event windows, the soak scenario's seeded
fault plan, a short streaming lockstep soak and its drift verdict."""

from __future__ import annotations

import dataclasses
import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from espsim.dbc.errors import ParameterError
from espsim.ecu.calibration import load_calibration
from espsim.hil.cli import main
from espsim.hil.report.envelope import Envelope, Windows
from espsim.hil.scenarios.scenario import load_scenario
from espsim.hil.scenarios.soak import SoakCycle, fault_plan, parse_fault
from espsim.plant.vehicle import load_vehicle

SOAK = Path(load_scenario("soak").path)


def _short_soak(tmp_path: Path, **changes: str) -> Path:
    """The packaged soak with a 30 s cycle and a fault every ~6 s (a run of 50 s has some)."""
    text = SOAK.read_text()
    values = {
        "cycle_s": "30.0",
        "fault_every_s": "6.0",
        "fault_duration_s": "1.0",
        "settle_s": "2.0",
        "epoch_s": "10.0",
        **changes,
    }
    lines = []
    for line in text.splitlines():
        key = line.split("=", 1)[0].strip()
        lines.append(f"{key} = {values[key]}" if key in values else line)
    path = tmp_path / "short-soak.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


# -- the envelope and the windows ----------------------------------------------------------
def test_the_envelope_keeps_min_max_and_mean_exactly_in_a_fixed_number_of_buckets() -> None:
    rng = np.random.default_rng(1)
    envelope = Envelope(width=2, capacity=8, bucket_s=0.1)
    times = np.arange(0.0, 100.0, 0.01)
    values = rng.normal(size=(times.size, 2))
    for chunk in range(0, times.size, 333):
        envelope.add(times[chunk : chunk + 333], values[chunk : chunk + 333])
    t, lo, hi, mean = envelope.series(1)
    assert t.size <= 8 and envelope.bucket_s >= 100.0 / 8
    assert lo.min() == values[:, 1].min() and hi.max() == values[:, 1].max()
    counts = envelope._n[envelope._n > 0]
    assert counts.sum() == times.size
    assert np.sum(mean * counts) == pytest.approx(values[:, 1].sum())


def test_the_windows_keep_the_first_and_the_latest_events_at_full_resolution() -> None:
    windows = Windows(pre_s=1.0, post_s=2.0, first=2, last=2)
    for k in range(100):
        t = np.arange(k * 10.0, (k + 1) * 10.0, 0.01)
        windows.add("m", t, t[:, None])
        if k % 10 == 5:
            windows.mark(k * 10.0 + 5.0, f"event {k}")
    windows.close_until(1e9)
    kept = windows.kept()
    assert windows.events == 10
    assert [w.label for w in kept] == ["event 5", "event 15", "event 85", "event 95"]
    t, v = kept[0].samples("m")
    assert t[0] == pytest.approx(54.0, abs=0.011) and t[-1] == pytest.approx(57.0, abs=0.011)
    assert np.all(np.diff(t) > 0) and np.array_equal(v[:, 0], t)


# -- the scenario ----------------------------------------------------------------------------
def test_the_fault_plan_is_seeded_one_at_a_time_and_settles_before_the_end() -> None:
    p = load_scenario("soak").params
    plan = fault_plan(p, 28800.0, seed=7)
    assert plan == fault_plan(p, 28800.0, seed=7)
    assert plan != fault_plan(p, 28800.0, seed=8)
    assert 60 < len(plan) < 130  # one every ~300 s of 8 h
    assert {f.kind for f in plan} == {
        "drop",
        "corrupt_crc",
        "freeze_counter",
        "value",
        "offset",
        "bus_off",
    }
    starts = [f.start_s for f in plan]
    assert starts[0] > p.cycle_s and starts == sorted(starts)
    for a, b in itertools.pairwise(plan):
        assert a.duration_s is not None and a.start_s + a.duration_s + p.settle_s <= b.start_s
    assert plan[-1].start_s + p.fault_duration_s + p.settle_s < 28800.0


def test_a_fault_spec_reads_the_fault_vocabulary_and_a_bad_one_is_refused(tmp_path: Path) -> None:
    fault = parse_fault("value IMU_YawRateAccel signal=IMU_YawRate value=0", 5.0, 2.0)
    assert (fault.kind, fault.start_s, fault.duration_s) == ("value", 5.0, 2.0)
    assert parse_fault("bit_flip SAS_SteeringAngle bit=3", 0.0, 1.0).kind == "bit_flip"
    bad = _short_soak(tmp_path)
    bad.write_text(bad.read_text().replace('"bus_off IMU"', '"melt IMU"'))
    with pytest.raises(ParameterError, match=r"soak\.faults.*melt"):
        load_scenario(bad)


def test_the_cycle_has_lane_changes_a_braking_and_low_friction() -> None:
    p = load_scenario("soak").params
    cycle = SoakCycle(p, road_mu=None)
    t = np.arange(0.0, 2 * p.cycle_s, 0.01)
    steer = np.array([cycle.steering_wheel_deg(x) for x in t])
    brake = np.array([cycle.brake_bar(x) for x in t])
    low = np.array([cycle.mu(x) is not None for x in t])
    assert steer.max() == pytest.approx(p.lane_change_deg, rel=1e-3)
    assert brake.max() == pytest.approx(p.brake_bar)
    assert 0.1 < low.mean() < 0.25  # the wet stretch: 17 % of each cycle
    first, second = t < p.cycle_s, t >= p.cycle_s
    assert np.allclose(steer[first], steer[second][: first.sum()], atol=1e-6)


# -- a streaming run -------------------------------------------------------------------------
def test_a_short_lockstep_soak_streams_injects_faults_and_judges_drift(tmp_path: Path) -> None:
    from espsim.hil.loop.run import RunConfig, run_lockstep
    from espsim.hil.report.drift import drift_verdict
    from espsim.hil.report.stream import StreamTrace

    scenario = load_scenario(_short_soak(tmp_path))
    cfg = RunConfig(
        scenario,
        load_vehicle("sedan"),
        load_calibration("sedan"),
        seed=1,  # bus_off IMU, drop SAS_SteeringAngle, freeze_counter HCU_BrakePressure
        duration_s=60.0,
        log_path=tmp_path / "soak.log",
    )
    result = run_lockstep(cfg)
    trace = result.trace
    assert isinstance(trace, StreamTrace) and result.truth is None
    m = result.evaluation
    assert m["faults_injected"] == len(fault_plan(scenario.params, 60.0, 1)) == 3
    assert m["cycles"] == 2 and 6 <= m["epochs"] <= 7  # a frame at t = 60 s opens the 7th
    assert m["events"] >= 2 * m["faults_injected"]
    assert m["frames_lost_clean"] == 0 and m["frames_rejected_clean"] == 0
    assert m["frames_lost_in_faults"] + m["frames_rejected_in_faults"] > 0
    assert m["dtcs_start"] == [] and m["dtcs_unexplained"] == [] and m["dtcs_active_end"] == []
    assert m["counter_wraps_min"] > 0 and m["esp_state_end"] in ("ready", "intervening")
    assert m["speed_error_max"] < scenario.params.max_speed_error_mps
    assert m["verdict"] == "pass"
    assert len(trace.windows.kept()) <= 16
    for envelope in trace.envelopes.values():
        assert envelope._n.size == 2048
    assert (tmp_path / "soak.log").stat().st_size > 1_000_000  # written as it went
    # an estimate that drifts fails the verdict
    last = max(trace.epochs)
    trace.epochs[last][0] *= [1.0, 100.0, 1.0]  # speed error: 10x the RMS in the last epoch
    drifted = drift_verdict(trace, scenario.params)
    assert drifted["speed_error_drift"] > 5.0 and drifted["verdict"] == "fail"


def test_espsim_run_reports_a_soak_with_its_drift_keys_and_a_report(tmp_path: Path) -> None:
    path = _short_soak(tmp_path)
    argv = [
        "run",
        "--lockstep",
        "--scenario",
        str(path),
        "--duration",
        "35",
        "--out",
        str(tmp_path),
    ]
    assert main(argv) == 0
    report = json.loads((tmp_path / "short-soak.json").read_text())
    assert report["maneuver"] == "soak" and report["verdict"] == "pass"
    for key in ("cycles", "faults_injected", "speed_error_drift", "dtcs_end", "counter_wraps_min"):
        assert key in report["metrics"]
    assert report["frames"]["ESP_Status"]["received"] > 1500  # 50 Hz
    assert (tmp_path / "short-soak.png").stat().st_size > 10_000


def test_a_whole_trace_kind_keeps_its_limit_in_the_library() -> None:
    from espsim.hil.loop.run import RunConfig, lockstep_limit, run_lockstep

    cfg = RunConfig(
        load_scenario("step-steer"),
        load_vehicle("sedan"),
        load_calibration("sedan"),
        duration_s=601,
    )
    assert lockstep_limit(cfg) == 600.0
    with pytest.raises(ParameterError, match="keeps its whole trace in memory"):
        run_lockstep(cfg)
    soak = dataclasses.replace(cfg, scenario=load_scenario("soak"), duration_s=28801.0)
    assert lockstep_limit(soak) == 28800.0
    with pytest.raises(ParameterError, match=r"outside 0\.05–28800 s of a lockstep run$"):
        run_lockstep(soak)


def test_the_rss_watch_reports_start_end_and_growth_of_live_processes() -> None:
    import os

    from espsim.hil.loop.procfs import RssWatch, rss_mb

    watch = RssWatch({"self": os.getpid(), "gone": 2**22 + 1})  # above pid_max's default
    watch.sample(first=True)
    ballast = bytearray(50_000_000)  # 50 MB, touched
    ballast[::4096] = b"x" * len(ballast[::4096])
    watch.sample(last=True)
    report = watch.report()
    assert set(report) == {"self"}
    entry = report["self"]
    assert entry["end"] - entry["start"] == pytest.approx(50.0, abs=5.0)
    assert entry["max"] == entry["end"] and entry["growth_pct"] > 10.0
    assert rss_mb(os.getpid()) == pytest.approx(entry["end"], abs=5.0)
    del ballast


def test_the_side_slip_error_counts_only_where_the_car_moves() -> None:
    """As the scenarios' metrics judge it (faster than ESTIMATE_FROM_MPS): near standstill
    the side slip atan(vy/vx) is not defined (the 8-hour soak's 51.4° came from a braking to
    2 km/h); the speed error counts everywhere."""
    from espsim.dbc import Codec
    from espsim.hil.report.stream import StreamTrace

    trace = StreamTrace(Codec(), truth=lambda: (0.0, 0.0, 0.0, 0.0, 0.0))
    cols = trace.columns["ESP_Status"]
    v = np.zeros((4, len(cols)))
    v[:, cols.index("ESP_SideSlipAngle")] = -48.0
    v[:, cols.index("true_side_slip_deg")] = 3.0
    v[:, cols.index("true_speed_kph")] = [2.0, 10.0, 30.0, 80.0]  # 0.6, 2.8, 8.3, 22 m/s
    v[:, cols.index("ESP_VehicleSpeed")] = v[:, cols.index("true_speed_kph")] + 3.6
    trace._errors("ESP_Status", np.array([1.0, 2.0, 3.0, 4.0]), v, np.ones(4, dtype=bool))
    stats = trace.epochs[0]
    assert stats[2, 0] == 2 and stats[2, 2] == pytest.approx(51.0)
    assert stats[0, 0] == 4 and stats[0, 2] == pytest.approx(1.0)


def test_a_soak_with_faults_gives_the_same_log_to_the_byte(tmp_path: Path) -> None:
    """The streaming runner writes its log as run_lockstep does (no wall clock in it), and the
    seeded faults land at the same frames: the same seed gives the same bytes."""
    from espsim.hil.loop.run import RunConfig, run_lockstep

    scenario = load_scenario(_short_soak(tmp_path))

    def run(name: str, seed: int = 1) -> bytes:
        log = tmp_path / name / "soak.asc"
        cfg = RunConfig(
            scenario,
            load_vehicle("sedan"),
            load_calibration("sedan"),
            seed=seed,
            duration_s=50.0,  # the first fault at 33-39 s
            log_path=log,
        )
        assert run_lockstep(cfg).evaluation["faults_injected"] >= 1
        return log.read_bytes()

    first = run("a")
    assert first == run("b")
    assert first != run("c", seed=2)
