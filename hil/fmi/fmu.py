"""A co-simulation FMU (FMI 2.0) loaded with fmpy: its variables by name, set inputs, step,
get outputs.

Values are exchanged in batches per FMI type (one ``fmi2SetReal`` for all real inputs, ...), so
a step costs a few fmpy calls whatever the number of variables.
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib
import logging
import shutil
import sys
import tempfile
import weakref
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from espsim.hil.fmi import FmiError, require

log = logging.getLogger(__name__)

NUMERIC_TYPES = ("Real", "Integer", "Boolean", "Enumeration")
"""FMI 2.0 types a map entry may use (String variables can only be parameters)."""


_PINNED: list[object] = []


def prepare_pythonfmu(unzipdir: str | Path) -> None:
    """Call before each instantiation of an FMU built with pythonfmu (≤ 0.7) in a process;
    does nothing for other FMUs.

    pythonfmu's binary releases its Python module's namespace once too often when it creates
    an instance (PythonFMU issue 228): the namespace is freed, so the next instance in the same
    process fails ("module has no attribute ...") or memory is corrupted. Importing the module
    first and holding one more reference to its namespace per instance keeps it alive."""
    resources = Path(unzipdir) / "resources"
    marker = resources / "slavemodule.txt"
    if not marker.is_file():
        return
    name = marker.read_text().strip()
    module = sys.modules.get(name)
    if module is None:
        sys.path.insert(0, str(resources))  # where pythonfmu's binary imports it from
        module = importlib.import_module(name)
    _PINNED.append(vars(module))


@dataclass(frozen=True)
class Variable:
    """One FMU variable as the map file checks it."""

    name: str
    reference: int
    type: str
    """FMI 2.0 type: Real, Integer, Boolean, Enumeration or String."""
    causality: str
    """input, output, parameter, calculatedParameter, local or independent."""
    variability: str


@dataclass(frozen=True)
class Description:
    """What espsim needs of an FMU's ``modelDescription.xml``."""

    path: Path
    fmi_version: str
    model_name: str
    variables: Mapping[str, Variable]
    raw: Any
    """fmpy's ModelDescription."""


def read_description(path: Path) -> Description:
    """The model description of the co-simulation FMU at ``path``; an :class:`FmiError` naming
    the file when it is missing, invalid, not FMI 2.0 or not for co-simulation."""
    fmpy = require("fmpy", "--ecu-fmu")
    path = Path(path)
    if not path.is_file():
        raise FmiError(f"{path}: no such FMU file")
    try:
        md = fmpy.read_model_description(str(path))
    except Exception as exc:
        raise FmiError(f"{path}: not a valid FMU: {type(exc).__name__}: {exc}") from exc
    if md.fmiVersion != "2.0":
        raise FmiError(
            f"{path}: FMI {md.fmiVersion} FMU; espsim's FMU ECU runs FMI 2.0 co-simulation FMUs"
        )
    if md.coSimulation is None:
        raise FmiError(f"{path}: a model-exchange FMU; the ECU must be a co-simulation FMU")
    variables = {
        v.name: Variable(
            v.name, int(v.valueReference), str(v.type), str(v.causality), str(v.variability)
        )
        for v in md.modelVariables
    }
    return Description(path, md.fmiVersion, md.modelName, variables, md)


class Fmu:
    """One instance of a co-simulation FMU, unpacked to a temporary folder until :meth:`close`
    (or until the object is garbage-collected)."""

    def __init__(self, description: Description, instance: str = "espsim") -> None:
        fmpy = require("fmpy", "--ecu-fmu")
        fmi2 = require("fmpy.fmi2", "--ecu-fmu")
        self.description = description
        md = description.raw
        folder = tempfile.mkdtemp(prefix="espsim-fmu-")
        self._cleanup = weakref.finalize(self, shutil.rmtree, folder, True)
        try:
            fmpy.extract(str(description.path), unzipdir=folder)
            self._fmu = fmi2.FMU2Slave(
                guid=md.guid,
                unzipDirectory=folder,
                modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName=instance,
            )
            self._callbacks = self._logger_callbacks(fmi2)
            prepare_pythonfmu(folder)
            self._fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        except Exception as exc:
            self._cleanup()
            raise FmiError(
                f"{description.path}: cannot instantiate the FMU: {type(exc).__name__}: {exc}"
            ) from exc
        self._instantiated = True
        self._start = 0.0
        self.steps = 0
        self.time = 0.0
        """The FMU's time: the start time plus the steps made, s."""

    def _logger_callbacks(self, fmi2: Any) -> Any:
        """fmpy's callbacks with a logger that keeps the FMU's last error (for the fault text)
        and passes its messages to Python logging."""
        self.last_error: str | None = None
        """The FMU's last message with status Error or Fatal."""

        def logger(_c: object, _name: bytes, status: int, category: bytes, message: bytes) -> None:
            text = message.decode("utf-8", "replace")
            if status >= 3:  # fmi2Error, fmi2Fatal
                self.last_error = text
            level = logging.WARNING if status >= 1 else logging.DEBUG
            log.log(level, "FMU %s [%s]: %s", self.description.model_name, category, text)

        callbacks = fmi2.fmi2CallbackFunctions()
        callbacks.logger = fmi2.fmi2CallbackLoggerTYPE(logger)
        callbacks.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmi2.calloc)
        callbacks.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmi2.free)
        with contextlib.suppress(Exception):  # fmpy formats printf-style messages with it
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(callbacks))
        return callbacks

    def initialize(self, start_s: float, parameters: Mapping[Variable, object]) -> None:
        """Set the parameters and initialise the FMU at ``start_s`` (s)."""
        fmu = self._fmu
        fmu.setupExperiment(startTime=start_s)
        for var, value in parameters.items():
            if var.type == "Real":
                fmu.setReal([var.reference], [float(value)])  # type: ignore[arg-type]
            elif var.type in ("Integer", "Enumeration"):
                fmu.setInteger([var.reference], [int(value)])  # type: ignore[call-overload]
            elif var.type == "Boolean":
                fmu.setBoolean([var.reference], [bool(value)])
            else:
                fmu.setString([var.reference], [str(value)])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        self._start = self.time = start_s

    def set(self, by_type: Mapping[str, tuple[Sequence[int], Sequence[float]]]) -> None:
        """Set inputs: per FMI type, the value references and their values."""
        fmu = self._fmu
        for kind, (refs, values) in by_type.items():
            if not refs:
                continue
            if kind == "Real":
                fmu.setReal(refs, values)
            elif kind == "Boolean":
                fmu.setBoolean(refs, [v != 0 for v in values])
            else:
                fmu.setInteger(refs, [round(v) for v in values])

    def get(self, by_type: Mapping[str, Sequence[int]]) -> dict[str, list[float]]:
        """Outputs per FMI type in the order of the given value references (Booleans as 0/1)."""
        fmu = self._fmu
        out: dict[str, list[float]] = {}
        for kind, refs in by_type.items():
            if not refs:
                out[kind] = []
            elif kind == "Real":
                out[kind] = [float(v) for v in fmu.getReal(refs)]
            elif kind == "Boolean":
                out[kind] = [1.0 if v else 0.0 for v in fmu.getBoolean(refs)]
            else:
                out[kind] = [float(v) for v in fmu.getInteger(refs)]
        return out

    def step(self, dt: float) -> None:
        """One communication step of ``dt`` s from :attr:`time`; raises when the FMU reports
        an error (fmpy's FMICallException). Time is counted in steps of the fixed ``dt``."""
        try:
            self._fmu.doStep(currentCommunicationPoint=self.time, communicationStepSize=dt)
        except Exception as exc:
            said = f" (the FMU: {self.last_error})" if self.last_error else ""
            raise FmiError(f"step at t={self.time:.3f} s failed: {exc}{said}") from exc
        self.steps += 1
        self.time = self._start + self.steps * dt

    def close(self) -> None:
        """Terminate and free the instance, remove the unpacked files (idempotent)."""
        if self._instantiated:
            self._instantiated = False
            with contextlib.suppress(Exception):  # an FMU in error may refuse; freed anyway
                self._fmu.terminate()
            self._fmu.freeInstance()
        self._cleanup()
