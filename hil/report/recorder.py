"""Recording a run: every frame a bus carries, decoded into a trace and written to a log."""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path

import can

from espsim.dbc.errors import EspsimError
from espsim.hil.report.trace import Trace


class LogFormatError(EspsimError, ValueError):
    """No python-can writer for the log file's extension (or its library is missing)."""


class LogWriteError(EspsimError, ValueError):
    """The log file cannot be created where it was asked for (a bad --log/--record path; not
    an OSError: the compiled EspsimError cannot share OSError's instance layout)."""


class Recorder:
    """A bus listener: decodes into a :class:`Trace` and writes a python-can log."""

    def __init__(self, bus: can.BusABC, trace: Trace, writer: can.Listener | None = None) -> None:
        self.bus = bus
        self.trace = trace
        self.writer = writer

    def poll(self, now: float) -> None:
        while (msg := self.bus.recv(timeout=0.0)) is not None:
            self.take(msg, now)

    def take(self, msg: can.Message, now: float | None = None) -> None:
        """Record ``msg``, at ``now`` (its arrival) or else at its own timestamp."""
        self.trace.on_frame(msg, msg.timestamp if now is None else now)
        if self.writer is not None:
            self.writer.on_message_received(msg)

    def record_until(
        self,
        stop: threading.Event,
        lock: threading.Lock | None = None,
        clock: Callable[[], float] | None = None,
    ) -> None:
        """A recording thread's loop: take every frame until ``stop``. ``clock`` (s) re-times
        each frame as it arrives; ``lock`` is held while it is recorded."""
        recv = self.bus.recv
        while not stop.is_set():
            msg = recv(timeout=0.05)
            if msg is None:
                continue
            if clock is not None:
                msg.timestamp = clock()
            if lock is None:
                self.take(msg)
            else:
                with lock:
                    self.take(msg)


def open_log(path: Path | None) -> can.Listener | None:
    """A python-can writer chosen by extension (.log = candump -L, .asc, .blf, .mf4, ...)."""
    if path is None:
        return None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        return can.Logger(str(path))
    except NotImplementedError as exc:  # e.g. .mf4 without asammdf
        raise LogFormatError(f"{path}: {exc} (pip install 'espsim[mf4]')") from None
    except ValueError as exc:  # an extension python-can has no writer for
        raise LogFormatError(f"{path}: {exc}") from None
    except OSError as exc:  # a folder that cannot be made, no permission, ...
        raise LogWriteError(f"{path}: cannot write the log: {exc.strerror or exc}") from None
