"""``espsim dbc``: the message table, as text and JSON, and its errors."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from espsim.dbc import Codec
from espsim.hil.cli import main


def test_table_lists_every_message(codec: Codec, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["dbc"]) == 0
    out = capsys.readouterr().out
    header = next(line for line in out.splitlines() if line.startswith("ID"))
    assert header.split() == ["ID", "Name", "Sender", "Receivers", "DLC", "Cycle", "ms", "E2E"]
    for spec in codec.network.messages:
        row = next(line for line in out.splitlines() if f" {spec.name} " in line)
        if spec.name.startswith("DIAG_"):  # event-driven ISO-TP frames
            assert row.split()[4:] == ["8", "-", "no"], row
            continue
        cells = row.split()
        assert cells[0] == f"0x{spec.frame_id:03X}"
        assert cells[2] == spec.senders[0]
        assert cells[3] == ",".join(spec.receivers)
        assert cells[4] == str(spec.length)
        assert float(cells[5]) == pytest.approx(spec.cycle_time_s * 1000)  # type: ignore[operator]
        assert cells[6:] == ["yes", "(P02)"]
    cyclic = [s for s in codec.network.messages if s.cycle_time_s]
    rate = sum(1 / s.cycle_time_s for s in cyclic)  # type: ignore[operator]
    # 47 bits of frame, interframe space included, plus 8 per data byte
    bits = sum((47 + 8 * s.length) / s.cycle_time_s for s in cyclic)  # type: ignore[operator]
    load = 100 * bits / 500_000
    assert f"Offered load: {rate:.0f} frames/s, {load:.1f} % of 500 kbit/s" in out
    # issue 13: the engine messages keep the offered load below 20 %; the SecOC authenticators
    # (issue 17 §5) travel only with --auth-key and add 4.4 points
    auth = sum((47 + 8 * s.length) / s.cycle_time_s for s in cyclic if s.name.endswith("Auth"))  # type: ignore[operator]
    assert 100 * (bits - auth) / 500_000 < 20.0
    assert load < 25.0


def test_json(codec: Codec, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["dbc", "--json", "--signals"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["bitrate"] == 500_000
    assert [m["name"] for m in data["messages"]] == [s.name for s in codec.network.messages]
    status = next(m for m in data["messages"] if m["name"] == "ESP_Status")
    assert status["cycle_time_ms"] == 20 and status["e2e"] is True
    state = next(s for s in status["signals"] if s["name"] == "ESP_State")
    assert state["choices"]["2"] == "Intervening"


def test_signals_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["dbc", "--signals"]) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.startswith("SAS_SteeringWheelAngle"))
    assert row.split() == [
        "SAS_SteeringWheelAngle",
        "16",
        "16",
        "yes",
        "0.1",
        "0",
        "-780",
        "780",
        "deg",
    ]


def test_bad_file_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["dbc", "--dbc", str(tmp_path / "missing.dbc")]) == 1
    err = capsys.readouterr().err
    assert "espsim: error:" in err and "missing.dbc" in err


@pytest.mark.processes
def test_console_script_is_installed() -> None:
    script = Path(sys.executable).with_name("espsim")
    command = [str(script)] if script.exists() else [shutil.which("espsim") or "espsim"]
    result = subprocess.run(
        [*command, "dbc"], capture_output=True, text=True, timeout=60, check=False
    )
    assert result.returncode == 0, result.stderr
    assert "ESP_BrakeRequest" in result.stdout
