"""espsim bench's arithmetic and report (the measurements themselves are not tests: these
machines are noisy). ``data/bench_report.json`` is a full ``espsim bench --json`` run."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest

from espsim.hil.bench.stats import stats
from espsim.hil.bench.targets import TARGETS, summary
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
    lockstep, ecu, latency, jitter, loss, server = rows
    assert lockstep["measured"] == r["lockstep"]["real_time_factor_inproc"]["median"]
    assert lockstep["met"] is True  # 61.6x
    assert jitter["met"] is False  # 2.03 ms
    assert server["met"] is False  # 96 950 frames/s
    assert loss["measured"] == 0
    assert loss["met"] is True
    r["lockstep"]["real_time_factor_inproc"]["median"] = 49.9
    r["processes"]["reaction_latency_ms"]["p99"] = 2.01
    r["bus_server"]["bus_server_2_clients"][0]["frames_per_s"] = 100_000.0
    lockstep, ecu, latency, jitter, loss, server = summary(r)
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
