"""Recording a run: every frame a bus carries, decoded into a trace and written to a log."""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import can

from espsim.dbc.errors import EspsimError
from espsim.hil.report.stream import StreamTrace
from espsim.hil.report.trace import Trace


class LogFormatError(EspsimError, ValueError):
    """No python-can writer for the log file's extension (or its library is missing)."""


class LogWriteError(EspsimError, ValueError):
    """The log file cannot be created where it was asked for (a bad --log/--record path; not
    an OSError: the compiled EspsimError cannot share OSError's instance layout)."""


DRAIN_LIMIT_S = 0.5
"""s: how long a recorder that stops takes the frames its bus still holds, at most (on a bus
that others keep busy it could take them for ever)."""


def write_failure(exc: OSError) -> str:
    """The message of a log that cannot be written any more (a full disk, ...)."""
    return f"cannot write the log: {exc.strerror or exc}"


class Recorder:
    """A bus listener: decodes into a :class:`Trace` and writes a python-can log.

    A log write that fails (a full disk) does not stop the recording: the writer is dropped,
    the trace goes on and :attr:`write_error` says what happened, for the run to stop on.
    """

    def __init__(
        self, bus: can.BusABC, trace: Trace | StreamTrace, writer: can.Listener | None = None
    ) -> None:
        self.bus = bus
        self.trace = trace
        self.writer = writer
        self.write_error: str | None = None

    def poll(self, now: float) -> None:
        while (msg := self.bus.recv(timeout=0.0)) is not None:
            self.take(msg, now)

    def take(self, msg: can.Message, now: float | None = None) -> None:
        """Record ``msg``, at ``now`` (its arrival) or else at its own timestamp."""
        self.trace.on_frame(msg, msg.timestamp if now is None else now)
        if self.writer is not None:
            try:
                self.writer.on_message_received(msg)
            except OSError as exc:
                self.write_error = write_failure(exc)
                self.writer = None

    def drain(self, limit_s: float = DRAIN_LIMIT_S) -> int:
        """Take what the bus still holds (it delivered it before it was stopped); the count."""
        taken = 0
        end = time.monotonic() + limit_s
        while time.monotonic() < end and (msg := self.bus.recv(timeout=0.0)) is not None:
            self.take(msg)
            taken += 1
        return taken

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


@contextlib.contextmanager
def recording(
    config: dict[str, Any], trace: Trace | StreamTrace, writer: can.Listener | None
) -> Iterator[Recorder]:
    """A recorder on its own python-can bus (``config``) in a thread. On the way out the
    thread stops and the frames still in the bus are taken before the bus is shut down."""
    bus = can.Bus(**config)
    recorder = Recorder(bus, trace, writer)
    stop = threading.Event()
    thread = threading.Thread(
        target=recorder.record_until, args=(stop,), name="espsim-recorder", daemon=True
    )
    thread.start()
    try:
        yield recorder
    finally:
        stop.set()
        thread.join(timeout=2.0)
        if not thread.is_alive():
            recorder.drain()
        bus.shutdown()


def replay(path: Path, trace: Trace | StreamTrace, writer: can.Listener | None) -> str | None:
    """A recording (candump log) into the trace and the user's log; a write failure of the
    user's log (returned) stops the writing, not the trace."""
    error = None
    for msg in can.LogReader(str(path)):
        trace.on_frame(msg, msg.timestamp)
        if writer is not None and error is None:
            try:
                writer.on_message_received(msg)
            except OSError as exc:
                error = write_failure(exc)
    return error


def close_log(writer: can.Listener | None) -> str | None:
    """Flush and close ``writer``; what failed (a full disk), or None."""
    if writer is None:
        return None
    try:
        writer.stop()
    except OSError as exc:
        return write_failure(exc)
    return None


def open_log(
    path: Path | None, *, lockstep: bool = False, drop_channel: bool = False
) -> can.Listener | None:
    """A python-can writer chosen by extension (.log = candump -L, .asc, .blf, .mf4, ...).
    ``lockstep``: no wall-clock time in the file (headers from the virtual epoch,
    :mod:`~espsim.hil.report.lockstep_log`), so the same seed gives the same bytes;
    ``drop_channel``: frames written without their channel name (python-can's virtual bus)."""
    if path is None:
        return None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if lockstep:
            from espsim.hil.report.lockstep_log import lockstep_writer

            return lockstep_writer(path, drop_channel=drop_channel)
        return can.Logger(str(path))
    except NotImplementedError as exc:  # e.g. .mf4 without asammdf
        raise LogFormatError(f"{path}: {exc} (pip install 'espsim[mf4]')") from None
    except ValueError as exc:  # an extension python-can has no writer for
        raise LogFormatError(f"{path}: {exc}") from None
    except OSError as exc:  # a folder that cannot be made, no permission, ...
        raise LogWriteError(f"{path}: cannot write the log: {exc.strerror or exc}") from None
