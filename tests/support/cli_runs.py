"""``espsim run`` called in-process, its JSON report back (tests of the ECU under test)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from espsim.hil.cli import main


def run_report(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], *extra: str
) -> dict[str, object]:
    """``espsim run`` of 2 s of step-steer into ``tmp_path`` with ``extra`` options; asserts it
    exits 0 and returns its report."""
    code = main(
        [
            "run",
            "--scenario",
            "step-steer",
            "--duration",
            "2",
            "--out",
            str(tmp_path),
            "--no-plot",
            "--json",
            *extra,
        ]
    )
    report: dict[str, object] = json.loads(capsys.readouterr().out)
    assert code == 0, report
    return report
