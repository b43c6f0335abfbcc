"""espsim bench's arithmetic and report (the measurements themselves are not tests: these
machines are noisy). ``data/bench_report.json`` is a full ``espsim bench --json`` run."""

from __future__ import annotations

import copy
import json
import time
from pathlib import Path
from typing import Any

import pytest

from espsim.hil.bench.processes import above_floor
from espsim.hil.bench.stats import stats
from espsim.hil.bench.targets import TARGETS, jitter_within_floor, summary
from espsim.hil.bench.timer_floor import SleepLoop, lateness_in_window, sleep_loop, timer_floor
from espsim.hil.commands.bench import print_table

REPORT = Path(__file__).parent / "data" / "bench_report.json"


def _report() -> dict[str, Any]:
    return copy.deepcopy(json.loads(REPORT.read_text()))


def test_stats_are_nearest_rank_percentiles() -> None:
    s = stats([float(v) for v in range(100, 0, -1)], scale=1000.0)
    assert s == {"median": 50_500.0, "p99": 99_000.0, "max": 100_000.0, "n": 100}
    assert stats([]) == {"median": None, "p99": None, "max": None, "n": 0}
    assert stats([3.0])["p99"] == 3.0


def test_summary_judges_each_target_from_its_figure() -> None:
    r = _report()
    rows = summary(r)
    assert [row["figure"] for row in rows] == list(TARGETS)
    lockstep, ecu, latency, jitter, loss, server, *_ = rows
    assert lockstep["measured"] == r["lockstep"]["real_time_factor_inproc"]["median"]
    assert lockstep["met"] is True  # 61.6x
    assert jitter["met"] is False  # 2.03 ms
    assert server["met"] is False  # 96 950 frames/s
    assert loss["measured"] == 0
    assert loss["met"] is True
    r["lockstep"]["real_time_factor_inproc"]["median"] = 49.9
    r["processes"]["reaction_latency_ms"]["p99"] = 2.01
    r["bus_server"]["bus_server_2_clients"][0]["frames_per_s"] = 100_000.0
    lockstep, ecu, latency, jitter, loss, server, *_ = summary(r)
    assert (lockstep["met"], latency["met"], server["met"]) == (False, False, True)
    assert ecu["met"] is True


def test_a_failed_process_run_leaves_its_targets_unjudged() -> None:
    r = _report()
    r["processes"] = {"error": ["the plant process exited with code 1"]}
    rows = {row["figure"]: row for row in summary(r)}
    assert rows["reaction latency over the bus server, p99"]["met"] is None
    assert rows["periodic transmit jitter, p99"]["measured"] is None


def test_the_table_shows_build_targets_and_comparisons(capsys: pytest.CaptureFixture[str]) -> None:
    r = _report()
    r["targets"] = summary(r)
    print_table(r)
    out = capsys.readouterr().out
    assert out.startswith("build: 33 modules compiled with mypyc")
    assert "inproc_pure_python 24.8x" in out
    assert "compiled / pure Python: 2.49x" in out
    assert "per simulated second, pure Python" in out
    assert "ESP_BrakeRequest" in out


def test_the_floor_is_the_lateness_of_the_wake_ups_inside_the_run() -> None:
    loop = SleepLoop(
        wakes_s=[99.9, 100.0, 100.5, 101.0, 101.2],
        elapsed_s=[0.0050, 0.0012, 0.0010, 0.0031, 0.0090],
    )
    late = lateness_in_window(loop, start_s=100.0, end_s=101.0, sleep_s=0.001)
    assert late == pytest.approx([0.0002, 0.0, 0.0021])
    assert lateness_in_window(loop, 200.0, 201.0) == []


def test_the_floor_pools_the_runs_and_keeps_each_runs_p99() -> None:
    first = [0.0001 * k for k in range(1, 101)]  # 0.1 ... 10 ms
    second = [0.0005] * 50
    floor = timer_floor([first, second], sleep_s=0.001)
    assert floor["sleep_ms"] == 1.0
    assert floor["lateness_ms"] == stats(first + second, 1000.0)
    assert floor["lateness_ms"]["n"] == 150
    assert floor["lateness_p99_per_run_ms"] == pytest.approx([9.9, 0.5])
    assert timer_floor([[]])["lateness_ms"]["p99"] is None


def test_each_messages_jitter_is_given_against_the_floor() -> None:
    assert above_floor(2.0, 0.75) == pytest.approx(1.25)
    assert above_floor(0.5, 0.75) == pytest.approx(-0.25)
    assert above_floor(None, 0.75) is None
    assert above_floor(2.0, None) is None


def test_the_jitter_target_follows_the_floor() -> None:
    assert jitter_within_floor(1.3, 0.8)
    assert not jitter_within_floor(1.31, 0.8)
    assert jitter_within_floor(1.31, 0.8, margin_ms=0.6)
    r = _report()  # worst message p99 2.027 ms
    r["processes"]["timer_floor"] = timer_floor([[0.0016] * 100])
    row = summary(r)[-1]
    assert row["figure"] == "periodic transmit jitter, p99, against the timer floor"
    assert row["measured"] == r["processes"]["transmit_jitter_p99_worst_ms"]
    assert (row["target"], row["met"]) == ("<= 1.60 + 0.5", True)
    r["processes"]["timer_floor"] = timer_floor([[0.0015] * 100])
    assert summary(r)[-1]["met"] is False
    old = {row["figure"]: row for row in summary(r)}["periodic transmit jitter, p99"]
    assert (old["target"], old["met"]) == ("<= 1", False)  # the absolute target stays


def test_without_a_floor_the_jitter_target_is_unjudged() -> None:
    r = _report()  # recorded before the floor was measured
    row = summary(r)[-1]
    assert (row["measured"], row["met"]) == (None, None)
    r["processes"] = {"error": ["the ECU process exited with code 1"]}
    assert summary(r)[-1]["met"] is None


def test_the_table_shows_the_floor_beside_each_messages_jitter(
    capsys: pytest.CaptureFixture[str],
) -> None:
    r = _report()
    p = r["processes"]
    p["timer_floor"] = timer_floor([[0.0004] * 99 + [0.0008]])
    p["transmit_jitter_p99_above_floor_ms"] = {
        name: above_floor(j["p99"], 0.4) for name, j in p["transmit_jitter_ms"].items()
    }
    r["targets"] = summary(r)
    print_table(r)
    out = capsys.readouterr().out
    assert "lateness median 0.400 ms, p99 0.400 ms (p99 per run 0.40 ms)" in out
    assert "ESP_Status           jitter median 0.172 ms, p99 2.027 ms, +1.627 ms" in out
    assert "periodic transmit jitter, p99, against the timer floor" in out


def test_the_sleep_loop_reports_every_wake_up() -> None:
    with sleep_loop(0.001) as loop:
        assert loop.wakes_s == []  # filled when the block ends
        time.sleep(0.05)
    assert len(loop.wakes_s) == len(loop.elapsed_s) > 0
    assert loop.wakes_s == sorted(loop.wakes_s)
