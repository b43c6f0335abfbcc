"""Arguments that several subcommands share, each set added by one function (as python-can's
``can.cli.add_bus_arguments`` adds the bus arguments), and their defaults, defined once.

Imports nothing heavy: ``espsim --help`` and every subcommand's parser load this module.
"""

from __future__ import annotations

import argparse
import math
from typing import TypedDict

from espsim.dbc.limits import (
    MAX_LOCKSTEP_DURATION_S,
    MAX_NODE_DURATION_S,
    MAX_REALTIME_DURATION_S,
    MIN_RUN_DURATION_S,
)

DEFAULT_SCENARIO = "sine-with-dwell"
"""The scenario of ``espsim run`` and ``espsim plant`` when none is given."""
DEFAULT_VEHICLE = "sedan"
"""The vehicle of ``espsim run``, ``plant`` and ``series`` when none is given."""
DEFAULT_CALIBRATION = DEFAULT_VEHICLE
"""The ECU calibration of ``espsim ecu`` when none is given: the one named like the vehicle."""
DEFAULT_SEED = 0
"""The sensor noise seed when none is given."""


class Range:
    """An argparse ``type``: a finite number in [low, high] (an int with ``integer``; 0 too
    with ``zero``, which then means "off"); anything else is a usage error naming the range.

    ``str(range)`` is the range as the option's help shows it: ``0.05–3600 s``.
    """

    def __init__(
        self,
        low: float,
        high: float,
        unit: str = "",
        *,
        integer: bool = False,
        low_open: bool = False,
        high_open: bool = False,
        zero: bool = False,
        text: str | None = None,
    ) -> None:
        self.low, self.high, self.unit = low, high, unit
        self.integer, self.low_open, self.high_open, self.zero = integer, low_open, high_open, zero
        self.text = text
        """How the help shows the range, where numbers would not say it well (hex IDs)."""
        self.__name__ = "integer" if integer else "number"  # argparse names the type by it

    def __call__(self, text: str) -> float:
        try:
            value: float = int(text, 0) if self.integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {self._kind}") from None
        if self.zero and value == 0:
            return value
        if not (math.isfinite(value) and self.contains(value)):
            raise argparse.ArgumentTypeError(f"{text} is outside {self}")
        return value

    def contains(self, value: float) -> bool:
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    @property
    def _kind(self) -> str:
        return "an integer" if self.integer else "a number"

    def __str__(self) -> str:
        def number(x: float) -> str:
            return str(int(x)) if x == int(x) and abs(x) < 1e10 else f"{x:g}"

        if self.text is not None:
            return self.text
        unit = f" {self.unit}" if self.unit else ""
        zero = "0 or " if self.zero else ""
        if self.low_open or self.high_open:  # an interval: [0, 1), (0, 2)
            left = "(" if self.low_open else "["
            right = ")" if self.high_open else "]"
            return f"{zero}{left}{number(self.low)}, {number(self.high)}{right}{unit}"
        return f"{zero}{number(self.low)}–{number(self.high)}{unit}"

    def __repr__(self) -> str:
        return f"Range({self})"


class RangedOption(TypedDict):
    type: Range
    help: str


def ranged(kind: Range, help: str) -> RangedOption:
    """``type`` and ``help`` of a numeric option: the help ends with the range."""
    return {"type": kind, "help": f"{help} ({kind})"}


SEED_RANGE = Range(0, 2**32 - 1, integer=True)
"""numpy's seed range."""
MU_RANGE = Range(0.0, 2.0, low_open=True, high_open=True)
"""Road friction, as the vehicle files allow it."""
BITRATE_RANGE = Range(10_000, 1_000_000, "bit/s", integer=True)
"""Classical CAN's nominal bitrates."""
DATA_BITRATE_RANGE = Range(10_000, 8_000_000, "bit/s", integer=True)
"""CAN FD's data-phase bitrates."""


LOCKSTEP_DURATION_RANGE = Range(MIN_RUN_DURATION_S, MAX_LOCKSTEP_DURATION_S, "s")
REALTIME_DURATION_RANGE = Range(MIN_RUN_DURATION_S, MAX_REALTIME_DURATION_S, "s")
NODE_DURATION_RANGE = Range(MIN_RUN_DURATION_S, MAX_NODE_DURATION_S, "s")


def add_bus_arguments(parser: argparse.ArgumentParser, group_title: str | None = None) -> None:
    """python-can's ``can.cli.add_bus_arguments`` with ranges on its numeric options
    (--bitrate, --data-bitrate)."""
    import can.cli

    can.cli.add_bus_arguments(parser, group_title=group_title)
    for action in parser._actions:
        if action.dest == "bitrate":
            action.type, action.help = BITRATE_RANGE, f"{action.help} ({BITRATE_RANGE})"
        elif action.dest == "data_bitrate":
            kind = DATA_BITRATE_RANGE
            action.type, action.help = kind, f"{action.help} ({kind})"


def add_scenario_arguments(
    parser: argparse.ArgumentParser,
    *,
    scenario: bool = True,
    calibration: bool = True,
    duration: bool = True,
    mu_help: str = "road friction (default: the scenario's, else the vehicle's)",
    duration_range: Range | None = None,
    duration_help: str = "simulated seconds (default: the scenario's)",
) -> None:
    """Add ``--scenario``, ``--vehicle``, ``--calibration``, ``--mu``, ``--seed`` and
    ``--duration`` (those asked for) to ``parser``, in one "scenario" group.

    The namespace gets ``scenario``, ``vehicle``, ``calibration`` (None: the calibration named
    like the vehicle), ``mu`` (None: the scenario's or the vehicle's), ``seed`` and
    ``duration`` (s; None: the scenario's).
    """
    group = parser.add_argument_group("scenario")
    duration_range = duration_range or REALTIME_DURATION_RANGE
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
    group.add_argument("--mu", **ranged(MU_RANGE, mu_help))
    group.add_argument(
        "--seed",
        default=DEFAULT_SEED,
        **ranged(SEED_RANGE, "sensor noise seed (default: %(default)s)"),
    )
    if duration:
        group.add_argument(
            "--duration",
            metavar="S",
            **ranged(duration_range, duration_help),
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
