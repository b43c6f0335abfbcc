"""Build espsim; the modules that run per frame or per simulation step are compiled with mypyc.

mypyc turns the same, type-annotated Python source into C extensions (about twice as fast
here); nothing is written twice. Every other setting is in ``pyproject.toml``.

The repository keeps the top-level folders ``dbc/``, ``ecu/``, ``plant/`` and ``hil/``; they
install as ``espsim.dbc``, ``espsim.ecu``, ``espsim.plant`` and ``espsim.hil`` (a package-dir
mapping; ``espsim`` itself is a namespace package). mypyc names a module by its place in the
file tree, so it compiles a copy staged as ``build/mypyc-stage/espsim/...``.

- ``ESPSIM_COMPILE=0`` at install time builds pure Python (no C compiler needed).
- Editable installs (``pip install -e .``) are pure Python, so an edited module takes effect
  without rebuilding.
- At run time ``ESPSIM_PURE_PYTHON=1`` imports the ``.py`` sources even where compiled modules
  are installed (see ``dbc/pure_python.py``).
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.build_ext import build_ext
from setuptools.errors import BaseError, CCompilerError

COMPILED = [
    # the codec: every frame
    "dbc/codec.py",
    "dbc/e2e.py",
    "dbc/e2e_sm.py",
    "dbc/errors.py",
    "dbc/network.py",
    "dbc/raw.py",
    "dbc/receive.py",
    "dbc/secoc.py",
    "dbc/spec.py",
    "dbc/transmit.py",
    "dbc/units.py",
    # the ECU: every 10 ms cycle and every received frame
    "ecu/abs.py",
    "ecu/allocation.py",
    "ecu/arbitration.py",
    "ecu/control.py",
    "ecu/diagnostics.py",
    "ecu/esc.py",
    "ecu/esp.py",
    "ecu/estimates.py",
    "ecu/estimator.py",
    "ecu/gains.py",
    "ecu/kalman.py",
    "ecu/model.py",
    "ecu/node.py",
    "ecu/plausibility.py",
    "ecu/reference.py",
    "ecu/reference_speed.py",
    "ecu/side_slip.py",
    "ecu/speed.py",
    "ecu/task.py",
    "ecu/tcs.py",
    # the plant: every 1 ms step
    "plant/driver.py",
    "plant/converter.py",
    "plant/drivetrain.py",
    "plant/ems.py",
    "plant/hydraulics.py",
    "plant/node.py",
    "plant/sensors.py",
    "plant/simulation.py",
    "plant/models/bicycle.py",
    "plant/models/four_wheel.py",
    "plant/models/state.py",
    "plant/models/tires.py",
    "plant/tires/magic_formula.py",
    "plant/tires/wheel.py",
    "plant/tires/tir.py",  # compiled with it: TirError subclasses the compiled ParameterError
    # the lockstep loop, its bus and its recorder; the modelled bus's frame lengths
    "hil/bus/canbits.py",
    "hil/bus/inproc.py",
    "hil/loop/clock.py",
    "hil/loop/lockstep.py",
    "hil/report/recorder.py",
    "hil/report/trace.py",
    # the FMU ECU's node: every poll and cycle (the FMU's own calls go through fmpy's ctypes)
    "hil/fmi/node.py",
]


def _compile() -> bool:
    if "editable_wheel" in sys.argv:  # pip install -e: keep the sources live
        return False
    flag = os.environ.get("ESPSIM_COMPILE", "1").strip().lower()
    if flag not in ("0", "1", "no", "yes", "false", "true"):
        raise SystemExit(f"ESPSIM_COMPILE must be 0 or 1, not {flag!r}")
    return flag in ("1", "yes", "true")


class BuildExt(build_ext):
    """build_ext that says how to do without a C compiler when compiling fails."""

    def run(self) -> None:
        try:
            super().run()
        except (BaseError, CCompilerError, OSError) as exc:
            raise SystemExit(
                f"espsim: compiling the mypyc modules failed: {exc}\n"
                "Install pure Python instead (slower, same behaviour): "
                "ESPSIM_COMPILE=0 pip install ."
            ) from exc


TOP_LEVEL = ("dbc", "ecu", "plant", "hil")
NAMESPACE = "espsim"
STAGE = Path("build") / "mypyc-stage"


def _stage() -> Path:
    """A copy of the sources laid out as the installed ``espsim`` namespace, for mypyc."""
    shutil.rmtree(STAGE, ignore_errors=True)
    for top in TOP_LEVEL:
        shutil.copytree(top, STAGE / NAMESPACE / top, ignore=shutil.ignore_patterns("__pycache__"))
    return STAGE


ext_modules = []
if _compile():
    from mypyc.build import mypycify

    stage = _stage()
    os.environ["MYPYPATH"] = str(stage)  # with --explicit-package-bases: espsim.dbc.codec, ...
    ext_modules = mypycify(
        [str(stage / NAMESPACE / path) for path in COMPILED] + ["--explicit-package-bases"],
        opt_level="3",
    )

packages = find_packages(include=[f"{top}*" for top in TOP_LEVEL])
setup(
    packages=[f"{NAMESPACE}.{package}" for package in packages],
    package_dir={f"{NAMESPACE}.{top}": top for top in TOP_LEVEL},
    ext_modules=ext_modules,
    cmdclass={"build_ext": BuildExt},
)
