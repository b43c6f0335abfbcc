"""The command lines of a run's child processes: ``espsim plant``, ``espsim ecu`` and the
python-can bus arguments they share."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from espsim.hil.fmi import EcuFmu
from espsim.hil.loop.rig import DEFAULT_ECU


def plant_arguments(
    scenario: str,
    vehicle: str,
    bus: dict[str, Any],
    *,
    seed: int,
    duration: float,
    mu: float | None,
    esp: bool,
    truth: Path | None = None,
    summary: Path | None = None,
    auth_key: Path | None = None,
) -> list[str]:
    """``espsim plant`` arguments of a run's plant process: it holds the car at the end, and
    with an ECU it starts on the ECU's first brake request (``auth_key``: on its
    authenticator, so the first pair is whole)."""
    return [
        "plant",
        "--scenario",
        scenario,
        "--vehicle",
        vehicle,
        *(["--mu", repr(mu)] if mu is not None else []),
        "--seed",
        str(seed),
        "--duration",
        repr(duration),
        *(["--truth", str(truth)] if truth is not None else []),
        *(["--summary", str(summary)] if summary is not None else []),
        "--hold",
        *(["--start-on", "ESP_BrakeRequest" + ("Auth" if auth_key else "")] if esp else []),
        *(["--auth-key", str(auth_key.resolve())] if auth_key is not None else []),
        *bus_arguments(bus),
    ]


def ecu_arguments(
    calibration: str,
    bus: dict[str, Any],
    *,
    off: bool = False,
    summary: Path | None = None,
    ecu: str = DEFAULT_ECU,
    fmu: EcuFmu | None = None,
    auth_key: Path | None = None,
) -> list[str]:
    """``espsim ecu`` arguments of a run's ECU process."""
    return [
        "ecu",
        "--calibration",
        calibration,
        *(["--ecu", ecu] if ecu != DEFAULT_ECU else []),
        *(
            ["--ecu-fmu", str(fmu.fmu.resolve()), "--fmu-map", str(fmu.map.resolve())]
            if fmu is not None
            else []
        ),
        *(["--off"] if off else []),
        *(["--summary", str(summary)] if summary is not None else []),
        *(["--auth-key", str(auth_key.resolve())] if auth_key is not None else []),
        *bus_arguments(bus),
    ]


def bus_arguments(config: dict[str, Any]) -> list[str]:
    """python-can settings as the ``-i/-c/-b/--bus-kwargs`` arguments of a child."""
    args: list[str] = []
    rest = dict(config)
    if "interface" in rest:
        args += ["-i", str(rest.pop("interface"))]
    if "channel" in rest:
        args += ["-c", str(rest.pop("channel"))]
    if "bitrate" in rest:
        args += ["-b", str(rest.pop("bitrate"))]
    if rest.pop("fd", False):
        args.append("--fd")
    if "data_bitrate" in rest:
        args += ["--data-bitrate", str(rest.pop("data_bitrate"))]
    if rest:
        args += ["--bus-kwargs", *(f"{k}={v}" for k, v in rest.items())]
    return args
