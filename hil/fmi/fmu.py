"""A co-simulation FMU (FMI 2.0 or 3.0) loaded with fmpy: its variables by name, set inputs,
step, get outputs.

:class:`Fmu` is the common part (unpacking, stepping, freeing); :class:`Fmu2` talks FMI 2.0
(fmpy's FMU2Slave), :class:`espsim.hil.fmi.fmu3.Fmu3` FMI 3.0 (FMU3Slave); :func:`open_fmu`
picks the one the model description asks for. Values are exchanged in batches per FMI type
(one ``fmi2SetReal`` or ``fmi3SetFloat64`` for all such inputs, ...), so a step costs a few
fmpy calls whatever the number of variables.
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

REAL_TYPES = ("Real", "Float32", "Float64")
"""Floating-point types: FMI 2.0's Real, FMI 3.0's Float32 and Float64."""
INTEGER_RANGES: Mapping[str, tuple[int, int]] = {
    "Integer": (-(2**31), 2**31 - 1),  # FMI 2.0
    "Enumeration": (-(2**31), 2**31 - 1),  # FMI 2.0: int; FMI 3.0: Int64 (checked as int32)
    "Int8": (-(2**7), 2**7 - 1),
    "UInt8": (0, 2**8 - 1),
    "Int16": (-(2**15), 2**15 - 1),
    "UInt16": (0, 2**16 - 1),
    "Int32": (-(2**31), 2**31 - 1),
    "UInt32": (0, 2**32 - 1),
    "Int64": (-(2**63), 2**63 - 1),
    "UInt64": (0, 2**64 - 1),
}
"""Integer types (FMI 2.0 and 3.0) and the values they hold."""
NUMERIC_TYPES = (*REAL_TYPES, *INTEGER_RANGES, "Boolean")
"""Types a map entry may use (String, Binary and Clock variables cannot be mapped; Strings
can be parameters)."""
VERSIONS = ("2.0", "3.0")
"""FMI versions espsim runs."""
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
    """FMI type as fmpy reports it: Real, Integer, Boolean, Enumeration or String (FMI 2.0);
    Float64, Float32, Int8 … UInt64, Boolean, Enumeration, String, Binary or Clock (3.0)."""
    causality: str
    """input, output, parameter, calculatedParameter, local or independent (3.0 also
    structuralParameter)."""
    variability: str
    array: bool = False
    """An FMI 3.0 array variable (with dimensions): not mappable."""


@dataclass(frozen=True)
class Description:
    """What espsim needs of an FMU's ``modelDescription.xml``."""

    path: Path
    fmi_version: str
    model_name: str
    variables: Mapping[str, Variable]
    raw: Any
    """fmpy's ModelDescription."""

    @property
    def fmi3(self) -> bool:
        """An FMI 3.0 FMU."""
        return self.fmi_version.startswith("3.")


def read_description(path: Path) -> Description:
    """The model description of the co-simulation FMU at ``path``; an :class:`FmiError` naming
    the file when it is missing, invalid, not FMI 2.0 or 3.0 or not for co-simulation."""
    fmpy = require("fmpy", "--ecu-fmu")
    path = Path(path)
    if not path.is_file():
        raise FmiError(f"{path}: no such FMU file")
    try:
        md = fmpy.read_model_description(str(path))
    except Exception as exc:
        raise FmiError(f"{path}: not a valid FMU: {type(exc).__name__}: {exc}") from exc
    version = str(md.fmiVersion)
    if version not in VERSIONS:
        raise FmiError(
            f"{path}: FMI {version} FMU; espsim's FMU ECU runs FMI "
            f"{' and '.join(VERSIONS)} co-simulation FMUs"
        )
    if md.coSimulation is None:
        kind, why = (
            ("a model-exchange", " (espsim does not integrate model-exchange FMUs)")
            if md.modelExchange is not None
            else ("a scheduled-execution", "")
        )
        raise FmiError(
            f"{path}: {kind} FMU (FMI {version}) without co-simulation; the ECU must be a "
            f"co-simulation FMU{why}"
        )
    variables = {
        v.name: Variable(
            v.name,
            int(v.valueReference),
            str(v.type),
            str(v.causality),
            str(v.variability),
            bool(getattr(v, "dimensions", None)),
        )
        for v in md.modelVariables
    }
    return Description(path, version, md.modelName, variables, md)


def open_fmu(description: Description, instance: str = "espsim") -> Fmu:
    """An instance of the FMU: :class:`Fmu2` or :class:`~espsim.hil.fmi.fmu3.Fmu3` as its FMI
    version asks."""
    if description.fmi3:
        from espsim.hil.fmi.fmu3 import Fmu3

        return Fmu3(description, instance)
    return Fmu2(description, instance)


class Fmu:
    """One instance of a co-simulation FMU, unpacked to a temporary folder until :meth:`close`
    (or until the object is garbage-collected). The FMI calls are the subclasses'."""

    FMPY_MODULE = ""
    """fmpy's module for the FMI version (fmpy.fmi2, fmpy.fmi3)."""

    def __init__(self, description: Description, instance: str = "espsim") -> None:
        fmpy = require("fmpy", "--ecu-fmu")
        api = require(self.FMPY_MODULE, "--ecu-fmu")
        self.description = description
        self.last_error: str | None = None
        """The FMU's last message with status Error or Fatal."""
        folder = tempfile.mkdtemp(prefix="espsim-fmu-")
        self._cleanup = weakref.finalize(self, shutil.rmtree, folder, True)
        try:
            fmpy.extract(str(description.path), unzipdir=folder)
            self._fmu = self._instantiate(api, folder, instance)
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

    def _instantiate(self, api: Any, folder: str, instance: str) -> Any:
        """fmpy's instance of the FMU unpacked in ``folder``, instantiated."""
        raise NotImplementedError

    def _log(self, status: int, category: bytes | None, message: bytes | None) -> None:
        """The FMU's log message: kept when its status is Error or Fatal (for the fault text),
        passed to Python logging."""
        text = (message or b"").decode("utf-8", "replace")
        if status >= 3:  # fmi2Error/fmi3Error, fmi2Fatal/fmi3Fatal
            self.last_error = text
        level = logging.WARNING if status >= 1 else logging.DEBUG
        where = (category or b"").decode("utf-8", "replace")
        log.log(level, "FMU %s [%s]: %s", self.description.model_name, where, text)

    def initialize(self, start_s: float, parameters: Mapping[Variable, object]) -> None:
        """Set the parameters and initialise the FMU at ``start_s`` (s)."""
        raise NotImplementedError

    def set(self, by_type: Mapping[str, tuple[Sequence[int], Sequence[float]]]) -> None:
        """Set inputs: per FMI type, the value references and their values."""
        raise NotImplementedError

    def get(self, by_type: Mapping[str, Sequence[int]]) -> dict[str, list[float]]:
        """Outputs per FMI type in the order of the given value references (Booleans as 0/1)."""
        raise NotImplementedError

    def _do_step(self, dt: float) -> None:
        """One FMI communication step of ``dt`` s from :attr:`time`."""
        raise NotImplementedError

    def step(self, dt: float) -> None:
        """One communication step of ``dt`` s from :attr:`time`; raises when the FMU reports
        an error (fmpy's FMICallException). Time is counted in steps of the fixed ``dt``."""
        try:
            self._do_step(dt)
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


class Fmu2(Fmu):
    """An FMI 2.0 co-simulation FMU (fmpy's FMU2Slave)."""

    FMPY_MODULE = "fmpy.fmi2"

    def _instantiate(self, api: Any, folder: str, instance: str) -> Any:
        md = self.description.raw
        fmu = api.FMU2Slave(
            guid=md.guid,
            unzipDirectory=folder,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=instance,
        )
        self._callbacks = self._logger_callbacks(api)
        prepare_pythonfmu(folder)
        fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        return fmu

    def _logger_callbacks(self, fmi2: Any) -> Any:
        """fmpy's callbacks with :meth:`_log` as the logger."""

        def logger(_c: object, _name: bytes, status: int, category: bytes, message: bytes) -> None:
            self._log(status, category, message)

        callbacks = fmi2.fmi2CallbackFunctions()
        callbacks.logger = fmi2.fmi2CallbackLoggerTYPE(logger)
        callbacks.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmi2.calloc)
        callbacks.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmi2.free)
        with contextlib.suppress(Exception):  # fmpy formats printf-style messages with it
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(callbacks))
        return callbacks

    def initialize(self, start_s: float, parameters: Mapping[Variable, object]) -> None:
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

    def _do_step(self, dt: float) -> None:
        self._fmu.doStep(currentCommunicationPoint=self.time, communicationStepSize=dt)
