"""External ECUs: the user's own process as the ECU on the bus.

``espsim run --ecu-command "CMD ..."`` (and the SIL fixture's ``ecu_command``) start CMD once
the bus is up, with the bus given twice: the token ``{bus}`` in CMD becomes python-can's
command-line arguments (``-i … -c … --bus-kwargs …``, what ``can.cli.add_bus_arguments``
parses) and the environment carries python-can's variables (``CAN_INTERFACE``, ``CAN_CHANNEL``,
``CAN_BITRATE``, and ``CAN_CONFIG``: the whole configuration as JSON), so ``can.Bus()`` without
arguments opens the same bus. The process runs in its own process group: stopping it (SIGTERM,
then SIGKILL) stops whatever it started too. ``--ecu external`` starts nothing and waits for an
ECU the user started.

Either way the plant holds its clock until the first ``ESP_BrakeRequest``;
:func:`wait_for_ecu` bounds that wait.
"""

from __future__ import annotations

import contextlib
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from espsim.dbc.errors import EspsimError
from espsim.hil.loop.processes import STOP_TIMEOUT_S, Child, ChildDiedError, bus_arguments

if TYPE_CHECKING:
    from espsim.hil.loop.run import RunConfig

BUS_TOKEN = "{bus}"
"""The token in an ECU command that becomes the bus's python-can arguments."""
DEFAULT_WAIT_S = 30.0
"""s: how long a run waits for an external ECU's first brake request by default."""
PLANT_STARTED = "espsim plant started"
"""The plant's line when the first brake request started its clock (``--start-on``)."""


class EcuCommandError(EspsimError, ValueError):
    """An ECU command that cannot be run (empty, not found, not executable)."""


class EcuWaitError(ChildDiedError):
    """No brake request from the external ECU within the bound."""


def split_command(command: str | Sequence[str]) -> list[str]:
    """A command line (shell-like quoting, :func:`shlex.split`) or an argument list as a list."""
    argv = shlex.split(command) if isinstance(command, str) else [str(a) for a in command]
    if not argv:
        raise EcuCommandError("the ECU command is empty")
    return argv


def check_command(command: str | Sequence[str]) -> list[str]:
    """:func:`split_command`, and a clear error when its program cannot be run."""
    argv = split_command(command)
    substitute(argv, {})  # {bus} placement
    if shutil.which(argv[0]) is None:
        raise EcuCommandError(
            f"cannot start the ECU command '{' '.join(argv)}': {argv[0]!r} is not an "
            "executable program (on PATH, or a path to one), e.g. "
            "'python examples/external_ecu.py {bus}'"
        )
    return argv


def substitute(argv: Sequence[str], bus: dict[str, Any]) -> list[str]:
    """``argv`` with every ``{bus}`` argument replaced by the bus's python-can arguments."""
    out: list[str] = []
    for arg in argv:
        if arg == BUS_TOKEN:
            out += bus_arguments(bus)
        elif BUS_TOKEN in arg:
            raise EcuCommandError(
                f"{BUS_TOKEN} must be an argument of its own in the ECU command, not inside {arg!r}"
            )
        else:
            out.append(arg)
    return out


def bus_environment(bus: dict[str, Any], base: dict[str, str] | None = None) -> dict[str, str]:
    """``base`` (this process's environment) with python-can's variables for ``bus``."""
    env = dict(os.environ if base is None else base)
    for key in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG"):
        env.pop(key, None)  # the user's own settings must not mix with this bus
    if "interface" in bus:
        env["CAN_INTERFACE"] = str(bus["interface"])
    if "channel" in bus:
        env["CAN_CHANNEL"] = str(bus["channel"])
    if "bitrate" in bus:
        env["CAN_BITRATE"] = str(bus["bitrate"])
    env["CAN_CONFIG"] = json.dumps(bus)
    return env


class ExternalEcu(Child):
    """The user's ECU command as a supervised child, in its own process group; its stdout and
    stderr go to one file (the tail of which explains its death)."""

    def __init__(
        self, command: str | Sequence[str], bus: dict[str, Any], work: Path, name: str = "ecu"
    ) -> None:
        given = check_command(command)
        argv = substitute(given, bus)
        label = f"ECU command '{' '.join(given)}'"
        super().__init__(name, [], work, env=bus_environment(bus), argv=argv, label=label)

    def stop(self) -> int | None:
        """SIGTERM to its process group, SIGKILL after a grace period; whatever it started
        is killed with it. Returns the exit code of the command."""
        proc = self.proc
        if proc.poll() is None:
            self._signal_group(signal.SIGTERM)
            try:
                proc.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self._signal_group(signal.SIGKILL)
                proc.wait()
        self._signal_group(signal.SIGKILL)  # what it started and left behind
        return super().stop()

    def _signal_group(self, sig: int) -> None:
        with contextlib.suppress(ProcessLookupError, PermissionError):  # the group is gone
            os.killpg(self.proc.pid, sig)


def wait_for_ecu(
    plant: Child,
    others: Iterable[Child],
    timeout_s: float,
    what: str,
    hint: str = "; --ecu-wait S sets the bound",
) -> float:
    """Block until the plant (started with ``--start-on ESP_BrakeRequest``) has its first
    brake request, i.e. the external ECU is on the bus and talking. A child dying is an error;
    so is no brake request within ``timeout_s`` (naming ``what`` was awaited, then ``hint``).
    Returns the seconds waited."""
    started = plant.line_waiter(PLANT_STARTED)
    children = [plant, *others]
    begin = time.monotonic()
    while not started.wait(0.01):
        for child in children:
            if child.proc.poll() is not None:
                raise child.died()
        waited = time.monotonic() - begin
        if waited > timeout_s:
            raise EcuWaitError(
                f"no ECU on the bus: waited {timeout_s:g} s for the first ESP_BrakeRequest "
                f"frame from {what} (the plant holds the car until it comes){hint}"
            )
    return time.monotonic() - begin


def start_external(
    cfg: RunConfig, plant: Child, children: list[Child], bus: dict[str, Any], work: Path
) -> ExternalEcu | None:
    """The external ECU of a run, once the plant is ready: ``cfg.ecu_command`` started on
    ``bus`` (and added to ``children``), or without one the ECU the user starts (this says
    where the bus is); then :func:`wait_for_ecu` (``cfg.ecu_wait_s``). Returns the started
    command's child, or None."""
    command, wait_s = cfg.ecu_command, cfg.ecu_wait_s
    bound = DEFAULT_WAIT_S if wait_s is None else wait_s
    ecu = None
    if command is not None:
        ecu = ExternalEcu(command, bus, work)
        children.append(ecu)
        what = ecu.label
    else:
        what = "the ECU you start (--ecu external)"
        print(
            f"espsim run: waiting up to {bound:g} s for your ECU on the bus: "
            f"{shlex.join(bus_arguments(bus))}",
            file=sys.stderr,
            flush=True,
        )
    wait_for_ecu(plant, [c for c in children if c is not plant], bound, what)
    return ecu
