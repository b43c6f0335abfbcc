"""A streaming run's memory does not grow with its length (issue 20): the peak RSS of a
lockstep soak of 600 s simulated is within 10 % of one of 60 s (the whole-trace runs grew by
≈ 0.33 MB per simulated second: +180 MB over the same span). Each run in a fresh process."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

CHILD = """
import resource, sys
from espsim.hil.cli import main
code = main(sys.argv[1:])
print("MAXRSS_KB", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
sys.exit(code)
"""


def _peak_rss_kb(duration_s: float, out: Path) -> tuple[int, dict[str, object]]:
    argv = ["run", "--lockstep", "--scenario", "soak", "--duration", f"{duration_s:g}"]
    argv += ["--no-plot", "--out", str(out)]
    done = subprocess.run(
        [sys.executable, "-c", CHILD, *argv], capture_output=True, text=True, timeout=1500
    )
    assert done.returncode == 0, done.stderr[-2000:]
    line = next(x for x in done.stdout.splitlines() if x.startswith("MAXRSS_KB"))
    return int(line.split()[1]), json.loads((out / "soak.json").read_text())


@pytest.mark.processes
@pytest.mark.timeout(1800)
def test_a_soak_peak_rss_does_not_grow_with_its_duration(tmp_path: Path) -> None:
    short_kb, _ = _peak_rss_kb(60.0, tmp_path / "short")
    long_kb, long = _peak_rss_kb(600.0, tmp_path / "long")
    assert long["simulated_time_s"] == pytest.approx(600.0)
    assert long["metrics"]["faults_injected"] >= 1  # the long run did its work
    print(f"peak RSS: 60 s {short_kb / 1024:.1f} MiB, 600 s {long_kb / 1024:.1f} MiB")
    assert long_kb <= 1.10 * short_kb, (short_kb, long_kb)
    assert (tmp_path / "long" / "soak.log").stat().st_size > 9 * (
        tmp_path / "short" / "soak.log"
    ).stat().st_size
