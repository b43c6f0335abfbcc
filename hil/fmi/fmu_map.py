"""The map file of an FMU ECU (``--fmu-map MAP.toml``): FMU variables to and from DBC signals.

Signals are named ``MESSAGE.SIGNAL`` and carry physical values in the DBC's units (deg, deg/s,
km/h, bar, %). An entry is a string or a table with ``convert`` (one of :data:`CONVERSIONS`),
then ``scale`` and ``offset`` (value = converted · scale + offset)::

    [inputs]      # FMU input = a signal of a message the ECU receives
    yaw_rate = { signal = "IMU_YawRateAccel.IMU_YawRate", convert = "deg->rad" }
    swa_deg = "SAS_SteeringAngle.SAS_SteeringWheelAngle"
    imu_ok = { valid = "IMU_YawRateAccel" }  # 1 while the message is usable (E2E, timeout)

    [outputs]     # a signal of an ECU message (ESP_BrakeRequest, ESP_EngineRequest,
                  # ESP_Status, ESP_Monitor) = FMU output
    "ESP_BrakeRequest.BrkReq_PressureFL" = "p_fl"
    "ESP_Status.ESP_YawRateRef" = { variable = "r_ref", convert = "rad->deg" }

    [defaults]    # values of unmapped output signals (otherwise 0, or the nearest DBC limit)
    "ESP_Status.ESP_State" = 1

    [parameters]  # FMU parameters, set before initialisation
    gain = 2.0

While an input's message is not usable the input holds the entry's ``default`` if it has one,
else the last accepted value (0 before the first). Unmapped ``ESP_Monitor`` signals carry the
node's own cycle-time figures; E2E counters and CRCs are always espsim's.

Every entry is checked against the FMU's model description and the DBC: an unknown variable
or signal, a wrong causality (an input mapped from an FMU output, ...) or a wrong type (a
fractional signal into an Integer or Int32, a signal whose range an integer type cannot hold, a
String variable, an FMI 3.0 array) is a
:class:`~espsim.dbc.errors.ParameterError` naming the file, the entry and both sides.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from espsim.dbc.errors import ParameterError
from espsim.dbc.paramfile import read_toml
from espsim.dbc.spec import MessageSpec, Network, SignalSpec
from espsim.dbc.units import KPH_PER_MPS
from espsim.hil.fmi.fmu import (
    INTEGER_RANGES,
    NUMERIC_TYPES,
    REAL_TYPES,
    Description,
    Variable,
)

ECU_NODE = "ESP"
"""The DBC node the FMU stands for: inputs come from what it receives, outputs go into what
it sends."""


def _kph_to_mps(v: float) -> float:
    return v / KPH_PER_MPS  # as espsim's ECU node converts


def _mps_to_kph(v: float) -> float:
    return v * KPH_PER_MPS


def _same(v: float) -> float:
    return v


CONVERSIONS: Mapping[str, Callable[[float], float]] = {
    "none": _same,
    "deg->rad": math.radians,
    "rad->deg": math.degrees,
    "km/h->m/s": _kph_to_mps,
    "m/s->km/h": _mps_to_kph,
}
"""Unit conversions an entry may name (``convert``), applied before ``scale`` and ``offset``."""


@dataclass(frozen=True)
class Scaling:
    """value = convert(x) · scale + offset."""

    convert: Callable[[float], float] = _same
    scale: float = 1.0
    offset: float = 0.0
    plain: bool = True
    """No conversion, scale 1, offset 0: integer signals stay integers."""

    def __call__(self, x: float) -> float:
        return self.convert(x) * self.scale + self.offset


@dataclass(frozen=True)
class InputEntry:
    """FMU input ``variable`` from ``message.signal`` (``signal`` None: 1 while usable)."""

    variable: Variable
    message: str
    signal: str | None
    scaling: Scaling
    default: float | None


@dataclass(frozen=True)
class OutputEntry:
    """``message.signal`` of an ECU message from FMU output ``variable``."""

    message: str
    signal: str
    variable: Variable
    scaling: Scaling


@dataclass(frozen=True)
class FmuMap:
    """A checked map file."""

    path: Path
    inputs: tuple[InputEntry, ...]
    outputs: tuple[OutputEntry, ...]
    defaults: Mapping[tuple[str, str], float]
    """(message, signal) -> value of unmapped output signals given in ``[defaults]``."""
    parameters: Mapping[Variable, object]


SECTIONS = ("inputs", "outputs", "defaults", "parameters")


def load_map(path: Path, fmu: Description, network: Network) -> FmuMap:
    """Read and check the map file at ``path`` against the FMU and the DBC ``network``."""
    path = Path(path)
    data = read_toml(path)
    checker = _Checker(str(path), fmu, network)
    for section in data:
        if section not in SECTIONS:
            checker.fail(section, None, f"unknown section; give {', '.join(SECTIONS)}")
    inputs = tuple(checker.input(k, v) for k, v in checker.section(data, "inputs").items())
    outputs = tuple(checker.output(k, v) for k, v in checker.section(data, "outputs").items())
    mapped = {(e.message, e.signal) for e in outputs}
    defaults: dict[tuple[str, str], float] = {}
    for key, value in checker.section(data, "defaults").items():
        where = checker.output_signal(f"[defaults] {key}", key, value)
        if where in mapped:
            checker.fail(f"[defaults] {key}", value, "the signal is mapped in [outputs] too")
        sig = network.message(where[0]).signal(where[1])
        if isinstance(value, bool) or not isinstance(value, int | float):
            checker.fail(f"[defaults] {key}", value, "give a number (physical value)")
        if not sig.minimum <= value <= sig.maximum:
            checker.fail(
                f"[defaults] {key}",
                value,
                f"outside the signal's range {sig.minimum:g}…{sig.maximum:g} {sig.unit}",
            )
        defaults[where] = float(value)
    parameters = {
        checker.parameter(k, v): v for k, v in checker.section(data, "parameters").items()
    }
    if not outputs:
        checker.fail("[outputs]", None, "maps no FMU output: the ECU would never brake")
    return FmuMap(path, inputs, outputs, defaults, parameters)


class _Checker:
    """The checks of one map file; every failure names the file, the entry and the value."""

    def __init__(self, file: str, fmu: Description, network: Network) -> None:
        self.file = file
        self.fmu = fmu
        self.network = network
        self.received = {m.name: m for m in network.messages if ECU_NODE in m.receivers}
        self.sent = {m.name: m for m in network.messages if ECU_NODE in m.senders}

    def fail(self, key: str, value: object, problem: str) -> Any:
        shown = "" if value is None else f" = {value!r}"
        raise ParameterError(self.file, f"{key}{shown}", problem)

    def section(self, data: Mapping[str, Any], name: str) -> dict[str, Any]:
        value = data.get(name, {})
        if not isinstance(value, dict):
            self.fail(f"[{name}]", value, "must be a table")
        return dict(value)

    # -- the FMU side --------------------------------------------------------------------------
    def variable(self, key: str, value: object, name: str, causality: str) -> Variable:
        var = self.fmu.variables.get(name)
        if var is None:
            known = sorted(v.name for v in self.fmu.variables.values() if v.causality == causality)
            self.fail(
                key,
                value,
                f"the FMU {self.fmu.path.name} has no variable {name!r} (its {causality}s: "
                f"{', '.join(known) or 'none'})",
            )
            raise AssertionError  # unreachable: fail raises
        if var.causality != causality:
            self.fail(
                key,
                value,
                f"FMU variable {name!r} has causality {var.causality}, not {causality}",
            )
        if var.array:
            self.fail(key, value, f"FMU variable {name!r} is an array; map scalar variables only")
        if causality != "parameter" and var.type not in NUMERIC_TYPES:
            self.fail(key, value, f"FMU variable {name!r} is a {var.type}; map numbers only")
        return var

    # -- the DBC side --------------------------------------------------------------------------
    def signal(
        self, key: str, value: object, text: str, messages: Mapping[str, MessageSpec], role: str
    ) -> tuple[MessageSpec, SignalSpec]:
        message, dot, signal = text.partition(".")
        if not dot:
            self.fail(key, value, f"{text!r}: write MESSAGE.SIGNAL")
        spec = messages.get(message)
        if spec is None:
            where = "no such DBC message" if message not in self._all() else f"not {role}"
            self.fail(key, value, f"{message!r}: {where} (give one of {', '.join(messages)})")
            raise AssertionError
        if signal in (spec.counter_signal, spec.crc_signal):
            self.fail(key, value, f"{text}: the E2E counter and CRC are espsim's, not mapped")
        if signal not in spec.payload_names:
            self.fail(
                key,
                value,
                f"DBC message {message} has no signal {signal!r} (its signals: "
                f"{', '.join(s.name for s in spec.signals)})",
            )
        return spec, spec.signal(signal)

    def _all(self) -> set[str]:
        return {m.name for m in self.network.messages}

    def output_signal(self, key: str, text: str, value: object) -> tuple[str, str]:
        spec, sig = self.signal(
            key, value, text, self.sent, f"a message the ECU ({ECU_NODE}) sends"
        )
        return spec.name, sig.name

    # -- entries -------------------------------------------------------------------------------
    def scaling(self, key: str, value: object, table: Mapping[str, Any]) -> Scaling:
        name = table.get("convert", "none")
        if name not in CONVERSIONS:
            self.fail(key, value, f"convert {name!r}: give one of {', '.join(CONVERSIONS)}")
        numbers = {}
        for field, default in (("scale", 1.0), ("offset", 0.0)):
            number = table.get(field, default)
            if isinstance(number, bool) or not isinstance(number, int | float):
                self.fail(key, value, f"{field} {number!r} is not a number")
            if not math.isfinite(number) or (field == "scale" and number == 0):
                self.fail(key, value, f"{field} {number!r} must be finite (and scale non-zero)")
            numbers[field] = float(number)
        plain = name == "none" and numbers["scale"] == 1.0 and numbers["offset"] == 0.0
        return Scaling(CONVERSIONS[name], numbers["scale"], numbers["offset"], plain)

    def table(self, key: str, value: object, main: str, allowed: tuple[str, ...]) -> dict[str, Any]:
        if isinstance(value, str):
            return {main: value}
        if not isinstance(value, dict):
            self.fail(key, value, f"give a string or a table with {main}")
            raise AssertionError
        unknown = sorted(set(value) - set(allowed))
        if unknown:
            self.fail(key, value, f"unknown key(s) {', '.join(unknown)}; give {', '.join(allowed)}")
        return value

    def input(self, name: str, value: object) -> InputEntry:
        key = f"[inputs] {name}"
        var = self.variable(key, value, name, "input")
        if isinstance(value, dict) and "valid" in value:
            table = self.table(key, value, "valid", ("valid",))
            message = table["valid"]
            if message not in self.received:
                self.fail(key, value, f"valid {message!r}: not a message the ECU receives")
            return InputEntry(var, message, None, Scaling(), None)
        allowed = ("signal", "convert", "scale", "offset", "default")
        table = self.table(key, value, "signal", allowed)
        role = f"a message the ECU ({ECU_NODE}) receives"
        spec, sig = self.signal(key, value, str(table.get("signal")), self.received, role)
        scaling = self.scaling(key, value, table)
        default = table.get("default")
        if default is not None and (
            isinstance(default, bool) or not isinstance(default, int | float)
        ):
            self.fail(key, value, f"default {default!r} is not a number")
        if var.type not in REAL_TYPES:
            integral = scaling.plain and float(sig.scale).is_integer()
            integral = integral and float(sig.offset).is_integer()
            if not integral:
                self.fail(
                    key,
                    value,
                    f"FMU input {name!r} is {var.type} but {spec.name}.{sig.name} is fractional "
                    f"(factor {sig.scale:g}, or converted/scaled): map it to a Real",
                )
            if var.type == "Boolean" and not (sig.minimum >= 0 and sig.maximum <= 1):
                self.fail(
                    key,
                    value,
                    f"FMU input {name!r} is Boolean but {spec.name}.{sig.name} ranges "
                    f"{sig.minimum:g}…{sig.maximum:g}",
                )
            low, high = INTEGER_RANGES.get(var.type, (sig.minimum, sig.maximum))
            if not low <= sig.minimum <= sig.maximum <= high:
                self.fail(
                    key,
                    value,
                    f"FMU input {name!r} is {var.type} ({low}…{high}) but {spec.name}.{sig.name} "
                    f"ranges {sig.minimum:g}…{sig.maximum:g}",
                )
        return InputEntry(
            var, spec.name, sig.name, scaling, None if default is None else float(default)
        )

    def output(self, text: str, value: object) -> OutputEntry:
        key = f"[outputs] {text}"
        table = self.table(key, value, "variable", ("variable", "convert", "scale", "offset"))
        message, signal = self.output_signal(key, text, value)
        var = self.variable(key, value, str(table.get("variable")), "output")
        return OutputEntry(message, signal, var, self.scaling(key, value, table))

    def parameter(self, name: str, value: object) -> Variable:
        key = f"[parameters] {name}"
        var = self.variable(key, value, name, "parameter")
        number = not isinstance(value, bool)
        if var.type in REAL_TYPES:
            ok = number and isinstance(value, int | float)
        elif var.type in INTEGER_RANGES:
            low, high = INTEGER_RANGES[var.type]
            ok = number and isinstance(value, int) and low <= value <= high
        else:
            ok = (var.type == "Boolean" and isinstance(value, bool)) or (
                var.type == "String" and isinstance(value, str)
            )
        if not ok:
            self.fail(key, value, f"FMU parameter {name!r} is a {var.type}: the value is not one")
        return var
