"""The ``espsim`` command: a thin dispatcher over one module per subcommand.

Only the module of the subcommand given is imported (``espsim --help`` imports none), so a
command's start-up pays for what that command uses and nothing else.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any, NamedTuple

from espsim.dbc.errors import EspsimError


class Command(NamedTuple):
    """A subcommand: its name, its module and the one line ``espsim --help`` shows for it.

    The module (in :data:`COMMAND_PACKAGE`) defines ``DESCRIPTION`` and
    ``add_arguments(parser)``, which adds the options and sets ``func`` (namespace -> exit
    code) as a default.
    """

    name: str
    module: str
    help: str


#: The subcommands, in the order ``espsim --help`` lists them.
COMMANDS: tuple[Command, ...] = (
    Command("dbc", "dbc_table", "print the CAN message table of the network"),
    Command(
        "analyze", "analyze", "linear handling analysis of a vehicle (Kus, poles, step-steer plots)"
    ),
    Command(
        "calibrate",
        "calibrate",
        "print the LQR gain schedule and filter settings of an ECU calibration",
    ),
    Command("run", "run", "run a scenario (plant + ECU) and report metrics, log and plots"),
    Command("bus", "bus", "serve a virtual CAN bus over TCP (socketcand protocol)"),
    Command(
        "plant",
        "plant",
        "run the plant (car, sensors, hydraulic unit) on a CAN bus in real time",
    ),
    Command("ecu", "ecu", "run the ESP ECU on a CAN bus in real time"),
    Command("export-fmu", "export_fmu", "export the plant as an FMI 2.0 co-simulation FMU"),
    Command("dump", "dump", "print live or logged CAN traffic, one decoded line per frame"),
    Command("diag", "diag", "UDS tester: DTCs, DIDs, sessions, the actuator test (ISO-TP)"),
    Command("scenarios", "scenarios", "list the scenarios"),
    Command("ecus", "ecus", "list the ECU algorithms and components --ecu and calibrations name"),
    Command("series", "series", "the FMVSS 126 sine-with-dwell amplitude series, ESP off and on"),
    Command(
        "campaign",
        "campaign",
        "sweep a matrix of run parameters on all cores or a Dask cluster, resumable",
    ),
    Command(
        "bench",
        "bench",
        "measure real-time factor, ECU compute, latency, jitter, loss and throughput",
    ),
)
COMMAND_PACKAGE = "espsim.hil.commands"


class VersionAction(argparse.Action):
    """``--version``: the version and the build, looked up only when asked for."""

    def __init__(self, option_strings: list[str], dest: str, **kwargs: Any) -> None:
        kwargs.setdefault("help", "print the version and the build (compiled or pure Python)")
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, *_: Any) -> None:
        print(f"espsim {version_text()}")
        parser.exit()


def version_text() -> str:
    """``0.1.0 (33 modules compiled with mypyc)``, ``0.1.0 (pure Python)``, ..."""
    from importlib.metadata import PackageNotFoundError, version

    from espsim.dbc.pure_python import build_info

    try:
        ver = version("espsim")
    except PackageNotFoundError:
        ver = "unknown"
    info = build_info()
    if info["compiled"]:
        build = f"{info['compiled_modules_installed']} modules compiled with mypyc"
    elif info["pure_python_forced"]:
        build = "pure Python (ESPSIM_PURE_PYTHON is set)"
    else:
        build = "pure Python"
    return f"{ver} ({build})"


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser with every subcommand; with ``only``, just that subcommand's
    module is imported and its options added (the others are listed by name and help)."""
    parser = argparse.ArgumentParser(
        prog="espsim",
        description="Vehicle CAN-bus ECU emulator for software-in-the-loop testing of an ESP.",
    )
    parser.add_argument("--version", action=VersionAction)
    parser.add_argument(
        "--debug",
        action="store_true",
        default=os.environ.get(DEBUG_VARIABLE, "") not in ("", "0"),
        help="show the traceback of an error instead of its one-line message (also in the "
        f"processes espsim starts; {DEBUG_VARIABLE}=1 sets it)",
    )
    parser.add_argument(
        "-v",
        "--verbose",
        action="count",
        default=_verbosity_from_environment(),
        help="more logging: -v information, -vv debugging (default: warnings only; also in "
        f"the processes espsim starts; {VERBOSE_VARIABLE}=N sets it)",
    )
    subparsers = parser.add_subparsers(title="commands", metavar="COMMAND", required=True)
    for command in COMMANDS:
        if only is not None and command.name != only:
            subparsers.add_parser(command.name, help=command.help)
            continue
        module = importlib.import_module(f"{COMMAND_PACKAGE}.{command.module}")
        sub = subparsers.add_parser(command.name, help=command.help, description=module.DESCRIPTION)
        module.add_arguments(sub)
    return parser


def command_named(argv: Sequence[str]) -> str:
    """The subcommand in ``argv``: the first word that is not an option ("" if none; the
    options before it take no value)."""
    return next((word for word in argv if not word.startswith("-")), "")


def configure_logging(verbosity: int, command: str) -> None:
    """Warnings by default, information with -v, debugging with -vv; each line named."""
    level = max(logging.DEBUG, logging.WARNING - 10 * verbosity)
    logging.basicConfig(level=level, format=f"espsim {command}: %(message)s")


def one_blas_thread() -> None:
    """Run BLAS (OpenBLAS under numpy and scipy) in one thread, unless the environment says
    otherwise: espsim's matrices are 2×2 to 4×4, and waking BLAS threads for them made the
    ECU's start-up (66 Riccati solutions) 6× slower on two cores (0.29 s against 0.05 s).
    Takes effect only when numpy is not yet imported; child processes inherit it."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


DEBUG_VARIABLE = "ESPSIM_DEBUG"
VERBOSE_VARIABLE = "ESPSIM_VERBOSE"


def _verbosity_from_environment() -> int:
    value = os.environ.get(VERBOSE_VARIABLE, "0").strip() or "0"
    return int(value) if value.isdigit() else 0


@contextlib.contextmanager
def passed_on_to_children(args: argparse.Namespace) -> Iterator[None]:
    """While a command runs, ``--debug`` and ``-v`` reach the plant, ECU and bus-server
    processes it starts (they inherit the environment); restored afterwards."""
    wanted = {DEBUG_VARIABLE: "1" if args.debug else None}
    wanted[VERBOSE_VARIABLE] = str(args.verbose) if args.verbose else None
    before = {name: os.environ.get(name) for name in wanted}
    os.environ.update({name: value for name, value in wanted.items() if value is not None})
    try:
        yield
    finally:
        for name, value in before.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``espsim`` console script; returns the exit code.

    The one error boundary: every failure ends as one line ``espsim: error: ...`` on stderr
    and exit 1 (argparse's usage errors exit 2 as argparse does), a traceback only with
    ``--debug``; output to a closed pipe (``espsim dbc | head``) ends quietly with 0.
    """
    one_blas_thread()
    words = list(sys.argv[1:] if argv is None else argv)
    command = command_named(words)
    args = build_parser(only=command).parse_args(words)
    configure_logging(args.verbose, command)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        with passed_on_to_children(args):
            return func(args)
    except KeyboardInterrupt:
        if args.debug:
            raise
        print("espsim: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        if stdout_closed():  # e.g. `espsim dbc | head`: the reader has all it wanted
            quiet_stdout()
            return 0
        if args.debug:
            raise
        print(f"espsim: error: {failure_text(sys.exc_info()[1])}", file=sys.stderr)
        return 1
    except Exception as exc:
        if args.debug:
            raise
        print(f"espsim: error: {failure_text(exc)}", file=sys.stderr)
        return 1


BUS_HINT = "is the bus server (espsim bus) or the CAN interface still there?"


def failure_text(exc: BaseException | None) -> str:
    """The one line that tells the user what failed and what to do."""
    import can

    if isinstance(exc, EspsimError):
        return str(exc)
    if isinstance(exc, (BrokenPipeError, ConnectionResetError, ConnectionAbortedError)):
        return f"lost the bus connection ({exc.strerror or type(exc).__name__}); {BUS_HINT}"
    if isinstance(exc, ConnectionRefusedError):
        return f"nothing listens at the bus address ({exc.strerror}); start espsim bus first"
    if isinstance(exc, can.CanError):
        cause = exc.__cause__ or exc.__context__
        if isinstance(cause, (BrokenPipeError, ConnectionResetError, ConnectionAbortedError)):
            return f"lost the bus connection ({cause.strerror or type(cause).__name__}); {BUS_HINT}"
        # python-can's socketcand client puts a formatted traceback into its message
        text = str(exc).split("Traceback (most recent call last)")[0].strip()
        return f"CAN bus: {text}; {BUS_HINT}"
    if isinstance(exc, MemoryError):
        return "out of memory; ask for a shorter run or fewer points (see --help for limits)"
    if isinstance(exc, OSError) and exc.filename is not None:
        return f"{exc.filename}: {exc.strerror or exc}"
    if isinstance(exc, OSError) and exc.strerror:
        return f"{exc.strerror} ({type(exc).__name__})"
    name = type(exc).__name__
    return f"unexpected {name}: {exc} (rerun with --debug for the traceback, and report it)"


def stdout_closed() -> bool:
    """True when standard output is a pipe or socket whose reader has gone (poll: POLLERR
    or POLLHUP on its descriptor), so a BrokenPipeError came from our output, not a bus."""
    import select

    try:
        fd = sys.__stdout__.fileno() if sys.__stdout__ is not None else 1
        poller = select.poll()
        poller.register(fd, select.POLLOUT)
        events = dict(poller.poll(0)).get(fd, 0)
    except (OSError, ValueError):
        return False
    return bool(events & (select.POLLERR | select.POLLHUP))


def quiet_stdout() -> None:
    """Point standard output at /dev/null, so the interpreter's final flush does not raise
    again (the recipe of Python's signal documentation)."""
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


if __name__ == "__main__":
    sys.exit(main())
