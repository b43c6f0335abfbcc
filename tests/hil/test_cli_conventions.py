"""CLI conventions: help on every option, ``--debug``, ``-v``, one ``--no-esp``, shared scenario
arguments."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from espsim.dbc.errors import EspsimError
from espsim.hil.cli import COMMANDS, build_parser, main
from espsim.hil.commands.options import DEFAULT_SCENARIO, DEFAULT_SEED, DEFAULT_VEHICLE


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    (action,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def test_every_option_of_every_command_has_help() -> None:
    parser = build_parser()
    commands = _subparsers(parser)
    assert list(commands) == [c.name for c in COMMANDS]
    missing = [
        f"{name} {'/'.join(action.option_strings) or action.dest}"
        for name, sub in [("espsim", parser), *commands.items()]
        for action in sub._actions
        if not isinstance(action, argparse._SubParsersAction) and not action.help
    ]
    assert missing == []
    assert all(sub.description for sub in commands.values())


def test_only_the_command_given_is_built() -> None:
    commands = _subparsers(build_parser(only="dbc"))
    assert {a.dest for a in commands["dbc"]._actions} >= {"signals", "json"}
    assert [a.dest for a in commands["run"]._actions] == ["help"]  # listed, not loaded


def test_scenario_arguments_are_the_same_wherever_they_appear() -> None:
    commands = _subparsers(build_parser())
    shared = ("--scenario", "--vehicle", "--calibration", "--mu", "--seed", "--duration")

    def options(name: str) -> dict[str, argparse.Action]:
        return {s: a for a in commands[name]._actions for s in a.option_strings if s in shared}

    run, plant, series = options("run"), options("plant"), options("series")
    assert set(run) == set(shared)
    assert set(plant) == set(shared) - {"--calibration"}
    assert set(series) == set(shared) - {"--scenario", "--duration"}
    for other in (plant, series):
        for option, action in other.items():
            assert (action.default, action.metavar) == (run[option].default, run[option].metavar)
            if option != "--duration":  # run's is wider: a lockstep soak runs up to 8 h
                assert action.type == run[option].type
    assert str(run["--duration"].type) == "0.05–28800 s"
    assert str(plant["--duration"].type) == "0.05–3600 s"
    assert run["--scenario"].default == DEFAULT_SCENARIO
    assert run["--vehicle"].default == DEFAULT_VEHICLE
    assert run["--seed"].default == DEFAULT_SEED


@pytest.mark.parametrize("spelling", ["--no-esp", "--off"])
def test_esp_off_is_no_esp_and_the_old_spelling_still_works(spelling: str) -> None:
    parser = build_parser(only="ecu")
    assert parser.parse_args(["ecu", spelling]).no_esp is True
    assert parser.parse_args(["ecu"]).no_esp is False
    assert build_parser(only="run").parse_args(["run", "--no-esp"]).no_esp is True


def test_hidden_aliases_are_not_listed(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["ecu", "--help"])
    text = capsys.readouterr().out
    assert "--no-esp" in text
    assert "--off" not in text


def test_debug_shows_the_traceback(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["run", "--lockstep", "--scenario", "nope", "--out", str(tmp_path)]
    assert main(argv) == 1
    assert "no such scenario" in capsys.readouterr().err
    with pytest.raises(EspsimError, match="no such scenario"):
        main(["--debug", *argv])


def test_help_speaks_of_vehicles_not_seed_numbers() -> None:
    commands = _subparsers(build_parser())
    texts = [sub.description or "" for sub in commands.values()]
    texts += [str(a.help) for sub in commands.values() for a in sub._actions]
    assert not [t for t in texts if "seed 0" in t.lower() or "seed-0" in t.lower()]


@pytest.mark.parametrize(("verbosity", "shown"), [(0, []), (1, ["info"]), (2, ["debug", "info"])])
def test_verbose_adds_logging(verbosity: int, shown: list[str]) -> None:
    code = (
        "import logging, sys\n"
        "from espsim.hil.cli import configure_logging\n"
        "configure_logging(int(sys.argv[1]), 'dbc')\n"
        "log = logging.getLogger('espsim.test')\n"
        "log.debug('debug'); log.info('info'); log.warning('warning')\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(verbosity)], capture_output=True, text=True, check=True
    )
    assert done.stderr.splitlines() == [f"espsim dbc: {m}" for m in [*shown, "warning"]]


def test_debug_and_verbosity_reach_the_processes_a_command_starts(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Children inherit them through the environment, only while the command runs."""
    import argparse
    import os

    from espsim.hil.cli import DEBUG_VARIABLE, VERBOSE_VARIABLE, passed_on_to_children

    monkeypatch.delenv(DEBUG_VARIABLE, raising=False)
    monkeypatch.setenv(VERBOSE_VARIABLE, "0")
    with passed_on_to_children(argparse.Namespace(debug=True, verbose=2)):
        assert os.environ[DEBUG_VARIABLE] == "1"
        assert os.environ[VERBOSE_VARIABLE] == "2"
        child = build_parser(only="dbc").parse_args(["dbc"])  # what a child's parser reads
        assert (child.debug, child.verbose) == (True, 2)
    assert DEBUG_VARIABLE not in os.environ
    assert os.environ[VERBOSE_VARIABLE] == "0"
    assert build_parser(only="dbc").parse_args(["dbc"]).debug is False
