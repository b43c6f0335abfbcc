"""Lockstep runs give the same frames, plant states and metrics to the last bit as the
recorded golden runs (``tests/support/golden.py``): refactorings change no behaviour."""

from __future__ import annotations

import json
from pathlib import Path

import golden
import pytest

GOLDEN = json.loads((Path(__file__).parent / "data" / "golden_lockstep.json").read_text())


@pytest.mark.parametrize("expected", GOLDEN, ids=lambda g: "-".join(map(str, g["run"])))
def test_a_lockstep_run_matches_its_golden_digest(expected: dict) -> None:
    got = golden.digest(*expected["run"])
    assert got["frames"] == expected["frames"]
    assert got["log"] == expected["log"]
    assert got["truth"] == expected["truth"]
    assert got["metrics"] == expected["metrics"]


def test_the_golden_runs_cover_both_lockstep_buses_and_esp_off() -> None:
    runs = [g["run"] for g in GOLDEN]
    assert {r[4] for r in runs} == {"inproc", "virtual"}
    assert {r[3] for r in runs} == {True, False}
    assert [r[:6] for r in runs] == [list(r) for r in golden.RUNS]
