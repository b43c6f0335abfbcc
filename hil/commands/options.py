"""Arguments that several subcommands share, each set added by one function (as python-can's
``can.cli.add_bus_arguments`` adds the bus arguments), and their defaults, defined once.

Imports nothing heavy: ``espsim --help`` and every subcommand's parser load this module.
"""

from __future__ import annotations

import argparse

DEFAULT_SCENARIO = "sine-with-dwell"
"""The scenario of ``espsim run`` and ``espsim plant`` when none is given."""
DEFAULT_VEHICLE = "sedan"
"""The vehicle of ``espsim run``, ``plant`` and ``series`` when none is given."""
DEFAULT_CALIBRATION = DEFAULT_VEHICLE
"""The ECU calibration of ``espsim ecu`` when none is given: the one named like the vehicle."""
DEFAULT_SEED = 0
"""The sensor noise seed when none is given."""


def add_scenario_arguments(
    parser: argparse.ArgumentParser,
    *,
    scenario: bool = True,
    calibration: bool = True,
    duration: bool = True,
    mu_help: str = "road friction (default: the scenario's, else the vehicle's)",
) -> None:
    """Add ``--scenario``, ``--vehicle``, ``--calibration``, ``--mu``, ``--seed`` and
    ``--duration`` (those asked for) to ``parser``, in one "scenario" group.

    The namespace gets ``scenario``, ``vehicle``, ``calibration`` (None: the calibration named
    like the vehicle), ``mu`` (None: the scenario's or the vehicle's), ``seed`` and
    ``duration`` (s; None: the scenario's).
    """
    group = parser.add_argument_group("scenario")
    if scenario:
        group.add_argument(
            "--scenario",
            default=DEFAULT_SCENARIO,
            metavar="NAME_OR_FILE",
            help="packaged scenario or TOML file (default: %(default)s; list: espsim scenarios)",
        )
    group.add_argument(
        "--vehicle",
        default=DEFAULT_VEHICLE,
        metavar="NAME_OR_FILE",
        help="the car: packaged vehicle name or TOML file (default: %(default)s)",
    )
    if calibration:
        group.add_argument(
            "--calibration",
            metavar="NAME_OR_FILE",
            help="ECU calibration, packaged name or TOML file (default: the one named like "
            "the vehicle)",
        )
    group.add_argument("--mu", type=float, help=mu_help)
    group.add_argument(
        "--seed",
        type=int,
        default=DEFAULT_SEED,
        help="sensor noise seed (default: %(default)s)",
    )
    if duration:
        group.add_argument(
            "--duration",
            type=float,
            metavar="S",
            help="simulated seconds (default: the scenario's)",
        )


def add_no_esp_argument(
    parser: argparse.ArgumentParser, help: str, *, aliases: tuple[str, ...] = ()
) -> None:
    """Add ``--no-esp`` (namespace ``no_esp``), the one spelling of "ESP switched off" across
    commands; ``aliases`` are older spellings that keep working but are not listed."""
    parser.add_argument("--no-esp", action="store_true", help=help)
    for alias in aliases:
        parser.add_argument(alias, dest="no_esp", action="store_true", help=argparse.SUPPRESS)


def add_ecu_argument(parser: argparse.ArgumentParser, *, external: bool = False) -> None:
    """Add ``--ecu NAME`` (namespace ``ecu``): the ECU algorithm under test, by the plug-in
    rules of :mod:`espsim.ecu.plugins`; with ``external`` also the value ``external``."""
    extra = "; external: start none, wait for the user's ECU on the bus" if external else ""
    parser.add_argument(
        "--ecu",
        default="espsim",
        metavar="NAME",
        help="the ECU algorithm: espsim (default), pd (a PD yaw-rate controller), an "
        f"entry point of the group espsim.ecus, or module:Class{extra} (list: espsim ecus)",
    )


AUTH_KEY_ENVIRONMENT = "ESPSIM_AUTH_KEY"
"""The key file when ``--auth-key`` is not given (a CI job or a shell profile sets it once)."""


def add_auth_argument(parser: argparse.ArgumentParser, who: str) -> None:
    """Add ``--auth-key FILE`` (default: ``$ESPSIM_AUTH_KEY``); the namespace gets
    ``auth_key`` (a path, or None: no authentication)."""
    import os

    parser.add_argument(
        "--auth-key",
        default=os.environ.get(AUTH_KEY_ENVIRONMENT) or None,
        metavar="FILE",
        help=f"authenticate the brake and engine requests (SecOC, AES-128-CMAC): {who}; FILE "
        "holds the 16-byte key (raw, or 32 hex digits); freshness state is kept next to it "
        f"(default: ${AUTH_KEY_ENVIRONMENT}, else off)",
    )
