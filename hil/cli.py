"""The ``espsim`` command: a thin dispatcher over one module per subcommand."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable, Sequence

from espsim.dbc.errors import EspsimError

#: Subcommand modules, in the order ``espsim --help`` lists them. Each defines
#: ``add_subparser(subparsers)`` and sets ``func`` (namespace -> exit code) as its default.
COMMAND_MODULES: tuple[str, ...] = (
    "espsim.hil.commands.dbc_table",
    "espsim.hil.commands.analyze",
    "espsim.hil.commands.calibrate",
    "espsim.hil.commands.run",
    "espsim.hil.commands.bus",
    "espsim.hil.commands.plant",
    "espsim.hil.commands.ecu",
    "espsim.hil.commands.dump",
    "espsim.hil.commands.scenarios",
    "espsim.hil.commands.series",
    "espsim.hil.commands.bench",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="espsim",
        description="Vehicle CAN-bus ECU emulator for software-in-the-loop testing of an ESP.",
    )
    from importlib.metadata import PackageNotFoundError, version

    try:
        ver = version("espsim")
    except PackageNotFoundError:
        ver = "unknown"
    from espsim.dbc.pure_python import build_info

    info = build_info()
    if info["compiled"]:
        build = f"{info['compiled_modules_installed']} modules compiled with mypyc"
    elif info["pure_python_forced"]:
        build = "pure Python (ESPSIM_PURE_PYTHON is set)"
    else:
        build = "pure Python"
    parser.add_argument("--version", action="version", version=f"espsim {ver} ({build})")
    subparsers = parser.add_subparsers(title="commands", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).add_subparser(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``espsim`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except EspsimError as exc:
        print(f"espsim: error: {exc}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # e.g. `espsim dbc | head`
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print("espsim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
