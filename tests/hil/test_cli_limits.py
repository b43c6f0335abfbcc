"""Every numeric option and parameter has a range that keeps memory and time bounded; an
impossible value is refused where it is given, blamed on the right option or key."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import pytest

from espsim.dbc.errors import ParameterError
from espsim.dbc.limits import (
    MAX_REALTIME_DURATION_S,
    MAX_SCHEDULE_POINTS,
    MAX_TRACE_DURATION_S,
)
from espsim.ecu.calibration import CALIBRATION_DIR, load_calibration
from espsim.hil.cli import COMMANDS, build_parser, main
from espsim.hil.commands.options import Range
from espsim.hil.testing.sil import Sil
from espsim.plant.vehicle import VEHICLE_DIR, load_vehicle

NUMBER_TYPES = (int, float)


def numeric_options() -> list[tuple[str, argparse.Action]]:
    """(command, action) of every option that takes a number, in every command."""
    found = []
    for command in COMMANDS:
        parser = build_parser(only=command.name)
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        found += _numeric(command.name, sub.choices[command.name])
    return found


def _numeric(name: str, parser: argparse.ArgumentParser) -> list[tuple[str, argparse.Action]]:
    """The numeric options of ``parser`` and of its own subcommands (espsim diag read ...)."""
    found = []
    for action in parser._actions:
        kind = action.type
        if isinstance(action, argparse._SubParsersAction):
            for op, sub in action.choices.items():
                found += _numeric(f"{name} {op}", sub)
        elif kind in NUMBER_TYPES or isinstance(kind, Range) or callable_number(kind):
            found.append((name, action))
    return found


def callable_number(kind: object) -> bool:
    """A type function that turns "1" into a number (a lambda like ``int(v, 0)``)."""
    if kind is None or isinstance(kind, type) or not callable(kind):
        return False
    try:
        return isinstance(kind("1"), NUMBER_TYPES)
    except (ValueError, TypeError, argparse.ArgumentTypeError):
        return False


def test_every_numeric_option_has_a_range_shown_in_its_help() -> None:
    options = numeric_options()
    assert len(options) >= 20  # run, plant, ecu, dump, bus, analyze, series, ... and the bus's
    for command, action in options:
        assert isinstance(action.type, Range), (command, action.option_strings)
        assert f"({action.type})" in (action.help or ""), (command, action.option_strings)


@pytest.mark.parametrize(
    ("text", "accepted"),
    [("0.05", True), ("3600", True), ("0.0005", False), ("inf", False), ("nan", False)],
)
def test_a_range_takes_finite_numbers_inside_it(text: str, accepted: bool) -> None:
    kind = Range(0.05, 3600.0, "s")
    assert str(kind) == "0.05–3600 s"
    if accepted:
        assert kind(text) == float(text)
    else:
        with pytest.raises(argparse.ArgumentTypeError, match=r"outside 0\.05–3600 s"):
            kind(text)


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "--duration", "0.0005"],
        ["run", "--duration", "inf"],
        ["run", "--duration", "nan"],
        ["run", "--duration", "1e12"],
        ["run", "--mu", "2"],
        ["run", "--seed", "-1"],
        ["run", "--ecu-wait", "0"],
        ["plant", "--duration", "-1"],
        ["ecu", "--duration", "1e9"],
        ["analyze", "--speed-kph", "inf"],
        ["analyze", "--duration", "1e9"],
        ["analyze", "--delta-rad", "nan"],
        ["calibrate", "--speed", "0"],
        ["series", "--max-a", "0"],
        ["series", "--max-a", "1e9"],
        ["export-fmu", "--plant", "x.fmu", "--speed", "-3"],
        ["dump", "--id", "0x20000000"],
        ["ecu", "--bitrate", "-5"],
    ],
)
def test_an_option_outside_its_range_is_a_usage_error(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {argv[1]}" in err.splitlines()[-1] or argv[1] in err
    assert "is outside" in err and "Traceback" not in err


@pytest.mark.parametrize(
    ("extra", "duration", "message"),
    [
        (
            ["--lockstep"],
            MAX_TRACE_DURATION_S + 1,
            "--lockstep runs 'sine-with-dwell' (it keeps its whole trace) at most 600 s",
        ),
        ([], MAX_REALTIME_DURATION_S + 1, "a real-time run lasts at most 3600 s"),
    ],
)
def test_a_run_longer_than_its_limit_is_refused_before_it_starts(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    extra: list[str],
    duration: float,
    message: str,
) -> None:
    argv = ["run", *extra, "--duration", str(duration), "--out", str(tmp_path)]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.splitlines() == [f"espsim: error: --duration: {duration:g} s: {message}"]
    assert not list(tmp_path.glob("*.json"))


def test_the_series_library_refuses_a_series_without_runs() -> None:
    from espsim.hil.scenarios.series import run_series

    vehicle = load_vehicle("sedan")
    with pytest.raises(ParameterError, match=r"max_a: 0 is outside 1\.5–20"):
        run_series(vehicle, load_calibration("sedan"), max_a=0)


# -- parameter files -----------------------------------------------------------------------
def _variant(tmp_path: Path, source: Path, old: str, new: str) -> Path:
    text = source.read_text()
    assert old in text, old
    path = tmp_path / source.name
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    ("old", "new", "key", "problem"),
    [
        ("schedule_max_speed_mps = 70.0", "schedule_max_speed_mps = 1e9", "schedule_max", "[0.1"),
        ("schedule_step_mps = 1.0", "schedule_step_mps = 1e-6", "schedule_step_mps", "1000"),
        ("q_r = 60.0", "q_r = 1e308", "controller.q_r", "must be in [1e-06, 1e+06]"),
        ("r_mz = 3e-6", "r_mz = 0.0", "controller.r_mz", "must be in [1e-12, 1]"),
        ("mu = 0.3", "mu = 1.5", "reference.mu", "must not exceed mu_max (1.0)"),
        ("mass_kg = 1610.0", "mass_kg = 1e300", "vehicle.mass_kg", "[100, 50000]"),
        ("cg_height_m = 0.55", "cg_height_m = 100.0", "vehicle.cg_height_m", "[0, 3]"),
        ("cg_height_m = 0.55", "cg_height_m = 1.6", "vehicle.cg_height_m", "track width"),
    ],
)
def test_calibration_values_out_of_range_name_their_key(
    old: str, new: str, key: str, problem: str, tmp_path: Path
) -> None:
    path = _variant(tmp_path, CALIBRATION_DIR / "sedan.toml", old, new)
    with pytest.raises(ParameterError) as error:
        load_calibration(path)
    assert error.value.file == str(path) and key in error.value.key
    assert problem in str(error.value)
    if "step" in key:
        assert f"more than {MAX_SCHEDULE_POINTS}" in str(error.value)


def test_weights_without_a_finite_stabilising_gain_are_refused() -> None:
    """Weights inside the keys' ranges solve; beyond them (a caller of lqr_gain directly)
    no finite Riccati solution is an error, not a silent K = [0, 0]."""
    from espsim.ecu.gains import GainDesignError, design_model, lqr_gain

    cal = load_calibration("sedan")
    model = design_model(cal.vehicle, cal.controller)
    k = lqr_gain(model, 22.0, 2.0, 60.0, 3e-6)
    assert all(math.isfinite(x) for x in k) and k != (0.0, 0.0)
    for q_r, r_mz in ((1e308, 3e-6), (60.0, 1e-300), (60.0, 1e300)):
        with pytest.raises(GainDesignError, match="LQR at 22 m/s"):
            lqr_gain(model, 22.0, 2.0, q_r, r_mz)


@pytest.mark.parametrize(
    ("old", "new", "key", "problem"),
    [
        ("mass_kg = 1610.0", "mass_kg = 1e300", "vehicle.mass_kg", "must be in [100, 50000]"),
        ("mass_kg = 1610.0", "mass_kg = 20000.0", "vehicle.mass_kg", "nominal load of sedan"),
        ("cg_height_m = 0.55", "cg_height_m = 100.0", "vehicle.cg_height_m", "[0, 3]"),
        ("cg_height_m = 0.55", "cg_height_m = 1.6", "vehicle.cg_height_m", "tip over at 0.49 g"),
        ("mu = 0.9", "mu = 1e9", "road.mu", "must be in (0, 2)"),
    ],
)
def test_vehicle_values_out_of_range_name_their_key(
    old: str, new: str, key: str, problem: str, tmp_path: Path
) -> None:
    path = _variant(tmp_path, VEHICLE_DIR / "sedan.toml", old, new)
    (tmp_path / "sedan.tir").write_bytes((VEHICLE_DIR / "sedan.tir").read_bytes())
    with pytest.raises(ParameterError) as error:
        load_vehicle(path)
    assert error.value.key == key and problem in str(error.value)


def test_any_parameter_beyond_the_magnitude_ceiling_is_refused(tmp_path: Path) -> None:
    """A key with no bound of its own (a cornering stiffness) still has the 1e8 ceiling."""
    old = "front_axle_cornering_stiffness_n_per_rad = 184066.0"
    path = _variant(tmp_path, VEHICLE_DIR / "sedan.toml", old, old.replace("184066.0", "1e300"))
    with pytest.raises(ParameterError, match=r"1e\+300 is beyond ±1e\+08"):
        load_vehicle(path)


def test_a_scenario_duration_has_a_limit(tmp_path: Path) -> None:
    from espsim.hil.scenarios.scenario import SCENARIO_DIR, load_scenario

    source = SCENARIO_DIR / "step-steer.toml"
    old = next(line for line in source.read_text().splitlines() if line.startswith("duration_s"))
    path = _variant(tmp_path, source, old, "duration_s = 1e12")
    with pytest.raises(
        ParameterError, match=r"duration_s: 1000000000000\.0 must be in \[0\.05, 3600\]"
    ):
        load_scenario(path)


# -- the SIL ------------------------------------------------------------------------------
@pytest.mark.parametrize("seconds", [-1.0, -1e-9, math.nan, math.inf, 1e12])
def test_the_sil_refuses_a_time_that_is_no_time(sil: Sil, seconds: float) -> None:
    with pytest.raises(ParameterError, match=r"Sil\.run: seconds"):
        sil.run(seconds)
    with pytest.raises(ParameterError, match=r"Sil\.run_until: within"):
        sil.run_until(lambda: True, seconds)


@pytest.mark.parametrize("duration", [1e12, math.inf, -1.0])
def test_the_lockstep_library_refuses_a_run_outside_its_limit(duration: float) -> None:
    from espsim.hil.loop.run import RunConfig, run_lockstep
    from espsim.hil.scenarios.scenario import load_scenario

    cfg = RunConfig(
        load_scenario("step-steer"),
        load_vehicle("sedan"),
        load_calibration("sedan"),
        duration_s=duration,
    )
    with pytest.raises(ParameterError, match="of a lockstep run"):
        run_lockstep(cfg)
