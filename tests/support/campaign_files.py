"""Small campaign files of real lockstep runs, and the CLI as a child process, for the tests
of the campaign's executors and of stopping and resuming it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

from waiting import wait_until

from espsim.hil.campaign.results import read_rows

ESPSIM = [sys.executable, "-m", "espsim.hil.cli"]
VOLATILE = ("wall_s", "worker")
"""What may differ between executors and between two runs of the same campaign."""


def campaign_file(tmp_path: Path, amplitudes: int = 2, duration_s: float = 3.0) -> Path:
    """A campaign of ``amplitudes`` × 2 μ × ESP off/on sine-with-dwell runs of ``duration_s``."""
    values = ", ".join(f"{1.5 + 0.5 * k:.1f}" for k in range(amplitudes))
    path = tmp_path / "sweep.toml"
    path.write_text(
        f"""\
[campaign]
name = "sweep"
seed = 11

[base]
duration_s = {duration_s}

[matrix]
amplitude_a = [{values}]
mu = [0.4, 0.9]
esp = [false, true]
"""
    )
    return path


def stable(row: dict[str, object]) -> dict[str, object]:
    """A row without what may differ between executors."""
    return {k: v for k, v in row.items() if k not in VOLATILE}


def by_id(rows: list[dict[str, object]]) -> list[dict[str, object]]:
    return sorted(map(stable, rows), key=lambda r: str(r["run_id"]))


def start_campaign(path: Path, out: Path, tag: str, *options: str) -> subprocess.Popen[str]:
    """``espsim campaign`` as a child (its own process group), its output to
    ``out/<tag>.out`` and ``out/<tag>.err``."""
    out.mkdir(parents=True, exist_ok=True)
    return subprocess.Popen(
        [*ESPSIM, "campaign", str(path), "--out", str(out), "--no-plot", *options],
        stdout=(out / f"{tag}.out").open("w"),
        stderr=(out / f"{tag}.err").open("w"),
        text=True,
        start_new_session=True,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )


def rows_at_least(out: Path, n: int, child: subprocess.Popen[str], timeout: float = 120) -> list:
    """The rows of ``out``'s results once there are ``n`` (fails if the child ends first)."""

    def enough() -> list[dict[str, object]] | None:
        assert child.poll() is None, f"the campaign ended ({child.returncode}) before {n} rows"
        rows = read_rows(out / "results.csv")
        return rows if len(rows) >= n else None

    return wait_until(enough, timeout, f"{n} rows in {out}/results.csv")


def finish(child: subprocess.Popen[str], timeout: float = 120) -> int:
    """The child's exit code; killed (its group) if it does not end within ``timeout`` s."""
    try:
        return child.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(child.pid, signal.SIGKILL)
        child.wait(timeout=30)
        raise
