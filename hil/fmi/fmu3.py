"""An FMI 3.0 co-simulation FMU through fmpy's FMU3Slave (the common part is
:class:`espsim.hil.fmi.fmu.Fmu`).

FMI 3.0 names its getters and setters after the type (``fmi3SetFloat64``, ``fmi3GetInt32``,
``fmi3SetBoolean`` …, an Enumeration through Int64), has no setupExperiment (the start time is
given to ``fmi3EnterInitializationMode``) and its ``fmi3DoStep`` also says whether the FMU wants
the simulation to end: espsim treats that as a failed step (the node goes to Fault). espsim
uses neither event mode nor early return, and maps scalar variables only (no arrays, clocks or
binaries).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, cast

from espsim.hil.fmi import FmiError
from espsim.hil.fmi.fmu import INTEGER_RANGES, REAL_TYPES, Fmu, Variable

_ACCESS = {"Enumeration": "Int64"}
"""FMI 3.0 type -> the type of its get/set functions (where they differ)."""


def _access(kind: str) -> str:
    return _ACCESS.get(kind, kind)


def _convert(kind: str) -> Callable[[float], object]:
    """How an input of FMI 3.0 type ``kind`` is passed from a float (espsim's value)."""
    if kind in REAL_TYPES:
        return float
    if kind == "Boolean":
        return bool
    if kind in INTEGER_RANGES:
        return round
    raise FmiError(f"FMI 3.0 type {kind} cannot be set from a number")


class Fmu3(Fmu):
    """An FMI 3.0 co-simulation FMU (fmpy's FMU3Slave)."""

    FMPY_MODULE = "fmpy.fmi3"

    def _instantiate(self, api: Any, folder: str, instance: str) -> Any:
        md = self.description.raw
        fmu = api.FMU3Slave(
            guid=md.guid,
            unzipDirectory=folder,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=instance,
        )

        def log_message(_env: object, status: int, category: bytes, message: bytes) -> None:
            self._log(status, category, message)

        fmu.instantiate(loggingOn=True, logMessage=log_message)  # fmpy keeps the callback
        return fmu

    def _setter(self, kind: str) -> Callable[[Sequence[int], Sequence[object]], None]:
        return cast(
            "Callable[[Sequence[int], Sequence[object]], None]",
            getattr(self._fmu, f"set{_access(kind)}"),
        )

    def _getter(self, kind: str) -> Callable[[Sequence[int]], Sequence[Any]]:
        return cast(
            "Callable[[Sequence[int]], Sequence[Any]]", getattr(self._fmu, f"get{_access(kind)}")
        )

    def initialize(self, start_s: float, parameters: Mapping[Variable, object]) -> None:
        for var, value in parameters.items():
            convert: Callable[[Any], object] = str if var.type == "String" else _convert(var.type)
            self._setter(var.type)([var.reference], [convert(value)])
        fmu = self._fmu
        fmu.enterInitializationMode(startTime=start_s)
        fmu.exitInitializationMode()
        self._start = self.time = start_s

    def set(self, by_type: Mapping[str, tuple[Sequence[int], Sequence[float]]]) -> None:
        for kind, (refs, values) in by_type.items():
            if refs:
                convert = _convert(kind)
                self._setter(kind)(refs, [convert(v) for v in values])

    def get(self, by_type: Mapping[str, Sequence[int]]) -> dict[str, list[float]]:
        out: dict[str, list[float]] = {}
        for kind, refs in by_type.items():
            if not refs:
                out[kind] = []
            elif kind == "Boolean":
                out[kind] = [1.0 if v else 0.0 for v in self._getter(kind)(refs)]
            else:
                out[kind] = [float(v) for v in self._getter(kind)(refs)]
        return out

    def _do_step(self, dt: float) -> None:
        _event, terminate, _early, _last = self._fmu.doStep(
            currentCommunicationPoint=self.time,
            communicationStepSize=dt,
            noSetFMUStatePriorToCurrentPoint=True,
        )
        if terminate:
            raise FmiError("the FMU asked to terminate the simulation (fmi3DoStep)")
