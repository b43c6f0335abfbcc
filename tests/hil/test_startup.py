"""Start-up: the CLI, the pytest plugin and a lockstep run without plots import neither
matplotlib nor filterpy (the default Kalman filter runs in plain floats)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

HEAVY = ("matplotlib", "filterpy")

REPORT = (
    "import json, sys\n"
    "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules} & set(sys.argv[1:]))))\n"
)


def _heavy_imports(code: str) -> list[str]:
    """The packages of HEAVY that ``code`` (run in a fresh interpreter) imported."""
    done = subprocess.run(
        [sys.executable, "-c", code + REPORT, *HEAVY],
        capture_output=True,
        text=True,
        check=True,
    )
    result: list[str] = json.loads(done.stdout.splitlines()[-1])
    return result


@pytest.mark.parametrize(
    "module", ["espsim.hil.cli", "espsim.hil.testing.pytest_plugin", "espsim.hil.commands.run"]
)
def test_importing_imports_no_plotting_or_filterpy(module: str) -> None:
    assert _heavy_imports(f"import {module}\n") == []


def _run(tmp_path: Path, *options: str) -> str:
    argv = ["run", "--lockstep", "--duration", "0.2", "--out", str(tmp_path), *options]
    return f"from espsim.hil.cli import main\nassert main({argv!r}) == 0\n"


def test_a_lockstep_run_without_plots_imports_neither(tmp_path: Path) -> None:
    assert _heavy_imports(_run(tmp_path, "--no-plot")) == []
    assert (tmp_path / "sine-with-dwell.json").is_file()


def test_the_check_sees_matplotlib_when_a_run_plots(tmp_path: Path) -> None:
    assert _heavy_imports(_run(tmp_path)) == ["matplotlib"]
    assert (tmp_path / "sine-with-dwell.png").is_file()
