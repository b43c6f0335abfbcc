"""The one exception root of espsim, and the errors every room shares."""

from __future__ import annotations


class EspsimError(Exception):
    """Root of every error espsim raises on purpose."""


class NetworkDefinitionError(EspsimError, ValueError):
    """The DBC file breaks the network contract (layout, E2E attributes, ...)."""


class UnknownMessageError(EspsimError, LookupError):
    """A message name or frame ID that the network does not define."""


class SignalError(EspsimError, ValueError):
    """Signals given to the encoder do not match the message's signals."""


class SignalRangeError(SignalError):
    """A physical value lies outside its signal's DBC minimum/maximum (or is not finite)."""

    def __init__(
        self, message: str, signal: str, value: object, minimum: float, maximum: float, unit: str
    ) -> None:
        self.message = message
        self.signal = signal
        self.value = value
        self.minimum = minimum
        self.maximum = maximum
        self.unit = unit
        unit_text = f" {unit}" if unit else ""
        super().__init__(
            f"{message}.{signal} = {value!r}{unit_text} is outside its allowed range "
            f"[{minimum:g}, {maximum:g}]{unit_text}"
        )


class ParameterError(EspsimError, ValueError):
    """A parameter file (vehicle, calibration, scenario) is missing, malformed or impossible.

    The message names the file, the key and the offending value.
    """

    def __init__(self, file: str, key: str, problem: str) -> None:
        self.file = file
        self.key = key
        self.problem = problem
        super().__init__(f"{file}: {key}: {problem}" if key else f"{file}: {problem}")


class LogFileError(ParameterError):
    """A bus log that cannot be read to its end (``espsim dump --file``): the file, and the
    frame where reading stopped. Here, not beside the log reader, because a class of an
    interpreted module cannot subclass this compiled one (mypyc)."""
