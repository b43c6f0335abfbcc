"""The checks of a campaign file's values: each names the file, the key and the value."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path

from espsim.dbc.errors import EspsimError, ParameterError

FILE_KEYS = ("scenario", "vehicle", "calibration")
"""The run keys whose value may be a TOML file (relative to the campaign file)."""


def located(value: object, key: str, campaign: Path | None) -> object:
    """A file value (``*.toml``) relative to the campaign file made absolute; others as given."""
    if key not in FILE_KEYS or not isinstance(value, str) or not value.endswith(".toml"):
        return value
    path = Path(value).expanduser()
    if not path.is_absolute() and campaign is not None:
        path = campaign.resolve().parent / path
    return str(path)


def number(file: str, where: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ParameterError(file, where, f"{value!r} is not a number")
    return float(value)


def maneuver_fields(file: str, scenarios: list[str], campaign: Path | None) -> set[str]:
    """The manoeuvre parameters of the campaign's scenarios (their union)."""
    from espsim.hil.scenarios.scenario import load_scenario

    out: set[str] = set()
    for name in scenarios:
        try:
            scenario = load_scenario(str(located(name, "scenario", campaign)))
        except ParameterError as exc:
            raise ParameterError(file, "scenario", f"{name!r}: {exc}") from None
        out |= {f.name for f in dataclasses.fields(scenario.params)}
    return out


def run_value(
    file: str,
    where: str,
    key: str,
    value: object,
    faults: Mapping[str, object],
    campaign: Path | None,
) -> None:
    """One value of a run key (:data:`espsim.hil.campaign.spec.RUN_KEYS`)."""
    from espsim.hil.campaign.spec import NO_FAULT, SEED_LIMIT

    if key == "esp":
        if not isinstance(value, bool):
            raise ParameterError(file, where, f"{value!r} is not true or false")
    elif key == "mu":
        mu = number(file, where, value)
        if not 0.0 < mu < 2.0:
            raise ParameterError(file, where, f"{value!r} is outside (0, 2)")
    elif key == "seed":
        if type(value) is not int or not 0 <= value < SEED_LIMIT:
            raise ParameterError(file, where, f"{value!r} is not an integer 0–{SEED_LIMIT - 1}")
    elif not isinstance(value, str):
        raise ParameterError(file, where, f"{value!r} is not a name")
    elif key == "fault":
        if value != NO_FAULT and value not in faults:
            names = ", ".join([NO_FAULT, *faults])
            raise ParameterError(file, where, f"{value!r} is not a fault of [faults]: {names}")
    else:
        try:
            _loads(key, str(located(value, key, campaign)))
        except EspsimError as exc:
            raise ParameterError(file, where, f"{value!r}: {exc}") from None


def _loads(key: str, value: str) -> None:
    if key == "scenario":
        from espsim.hil.scenarios.scenario import load_scenario

        load_scenario(value)
    elif key == "vehicle":
        from espsim.plant.vehicle import load_vehicle

        load_vehicle(value)
    elif key == "calibration":
        from espsim.ecu.calibration import load_calibration

        load_calibration(value)
    elif key == "ecu":
        from espsim.ecu.plugins import ECUS, validate

        validate(ECUS, value)
