"""A candump -L log written from encoded frames decodes with the real ``cantools decode``."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import can
import pytest
from codec_strategies import corner_values

from espsim.dbc import DBC_PATH, Codec


def _cantools_command() -> list[str]:
    script = Path(sys.executable).with_name("cantools")
    if script.exists():
        return [str(script)]
    found = shutil.which("cantools")
    return [found] if found else [sys.executable, "-m", "cantools"]


@pytest.mark.processes
def test_log_decodes_with_cantools_decode(codec: Codec, tmp_path: Path) -> None:
    tx = codec.transmitter()
    log = tmp_path / "trace.log"
    sas = corner_values(codec.network.message("SAS_SteeringAngle"), "min")
    sas["SAS_SteeringWheelAngle"] = -123.4
    with can.Logger(str(log)) as writer:  # the .log extension selects candump -L
        for i, spec in enumerate(codec.network.messages):
            values = sas if spec.name == "SAS_SteeringAngle" else corner_values(spec, "max")
            msg = tx.encode(spec.name, values, timestamp=1.0 + 0.001 * i)
            msg.channel = "vcan0"
            writer.on_message_received(msg)
    text = log.read_text()
    assert text.startswith("(1.000000) vcan0 090#")  # candump -L: (time) channel ID#DATA
    assert len(text.splitlines()) == len(codec.network)
    result = subprocess.run(
        [*_cantools_command(), "decode", str(DBC_PATH)],
        input=text,
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    lines = [line for line in result.stdout.splitlines() if line.strip()]
    decoded = [line for line in lines if "::" in line]
    assert len(decoded) == len(codec.network)
    for spec in codec.network.messages:
        assert f"{spec.name}(" in result.stdout, spec.name
    assert "SAS_SteeringWheelAngle: -123.4 deg" in result.stdout
    assert "ESP_State: Off" in result.stdout  # value tables decode too
