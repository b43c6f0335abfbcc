"""The mypyc-compiled build and the pure-Python sources behave the same (setup.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from espsim.dbc.pure_python import ENVIRONMENT_VARIABLE, build_info, installed_compiled_modules

# A full sine-with-dwell in lockstep: its bus log and a digest of the plant's true states.
RUN = r"""
import hashlib, json, sys
from pathlib import Path
from espsim.dbc.pure_python import compiled_modules
from espsim.ecu.calibration import load_calibration
from espsim.hil.loop.run import RunConfig, run_lockstep
from espsim.hil.report.trace import TRUTH_FIELDS
from espsim.hil.scenarios.scenario import load_scenario
from espsim.plant.vehicle import load_vehicle

cfg = RunConfig(load_scenario("sine-with-dwell"), load_vehicle("sedan"),
                load_calibration("sedan"), bus="inproc", log_path=Path(sys.argv[1]))
result = run_lockstep(cfg)
truth = hashlib.sha256()
for name in TRUTH_FIELDS:
    truth.update(result.truth.array(name).tobytes())
print(json.dumps({"compiled": compiled_modules(), "truth": truth.hexdigest(),
                  "verdict": result.evaluation["verdict"]}))
"""


def _run(tmp_path: Path, pure: bool) -> tuple[dict[str, object], list[str]]:
    env = {k: v for k, v in os.environ.items() if k != ENVIRONMENT_VARIABLE}
    if pure:
        env[ENVIRONMENT_VARIABLE] = "1"
    log = tmp_path / f"{'pure' if pure else 'default'}.log"
    result = subprocess.run(
        [sys.executable, "-c", RUN, str(log)],
        cwd=tmp_path,  # not the checkout: the installed espsim
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    # ESP_Monitor (0x1A8) reports the ECU's measured compute time: the one wall-clock signal
    frames = [line for line in log.read_text().splitlines() if " 1A8#" not in line]
    return json.loads(result.stdout.strip().splitlines()[-1]), frames


@pytest.mark.processes
@pytest.mark.skipif(
    not installed_compiled_modules(),
    reason="nothing is compiled (an editable or ESPSIM_COMPILE=0 install): the comparison "
    "would run pure Python against pure Python",
)
def test_compiled_and_pure_python_runs_give_identical_frames_and_states(tmp_path: Path) -> None:
    default, default_log = _run(tmp_path, pure=False)
    pure, pure_log = _run(tmp_path, pure=True)
    assert pure["compiled"] == []  # ESPSIM_PURE_PYTHON loaded every module from source
    assert "espsim.plant.models.four_wheel" in default["compiled"]  # type: ignore[operator]
    assert "espsim.dbc.receive" in default["compiled"]  # type: ignore[operator]
    assert len(default_log) > 2500  # every frame of the run, 5 s at 550 frames/s
    assert default_log == pure_log  # every frame, bit for bit and at the same time
    assert default["truth"] == pure["truth"]
    assert default["verdict"] == pure["verdict"] == "pass"


@pytest.mark.skipif(
    os.environ.get("ESPSIM_EXPECT_INSTALLED") != "1", reason="only under .ci/run's plain install"
)
def test_a_plain_install_is_compiled() -> None:
    """.ci/run installs like a user: the per-frame and per-step modules must be compiled."""
    installed = installed_compiled_modules()
    for name in ("dbc.receive", "dbc.transmit", "ecu.esp", "ecu.node", "plant.simulation"):
        module = f"espsim.{name}"
        assert module in installed
    info = build_info()
    assert info["compiled"] is (os.environ.get(ENVIRONMENT_VARIABLE, "") in ("", "0"))
