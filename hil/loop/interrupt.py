"""Stopping ``espsim run`` on a signal: SIGINT, SIGTERM and SIGHUP alike.

The first of them raises :class:`RunInterrupted` in the main thread while the run waits or
runs (:meth:`StopSignals.armed`); elsewhere, e.g. while it tears down, it is only noted, so
the teardown (children stopped in order, the log flushed, the metrics written) is not cut
short. Later signals are ignored while the handlers are installed. The exit code is 128 + the
signal's number (130 SIGINT, 143 SIGTERM, 129 SIGHUP), as a shell reports a process it killed.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator
from typing import Any

STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class RunInterrupted(KeyboardInterrupt):
    """A stop signal arrived (a KeyboardInterrupt, so code that lets Ctrl-C through lets
    this through too)."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(self.name)

    @property
    def name(self) -> str:
        """``SIGTERM``, ..."""
        return signal.Signals(self.signum).name

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


class StopSignals:
    """The handlers of :data:`STOP_SIGNALS` while installed (see :meth:`installed`)."""

    def __init__(self) -> None:
        self.signum: int | None = None
        """The first stop signal received, None if none."""
        self._armed = False

    @property
    def name(self) -> str | None:
        return None if self.signum is None else signal.Signals(self.signum).name

    def _handler(self, signum: int, frame: Any) -> None:
        if self.signum is not None:
            return  # already stopping: one teardown is enough
        self.signum = signum
        if self._armed:
            raise RunInterrupted(signum)

    @contextlib.contextmanager
    def armed(self) -> Iterator[None]:
        """Inside this block a stop signal raises :class:`RunInterrupted` (at once on entry
        if one came before); outside it is only noted (:attr:`signum`)."""
        if self.signum is not None:
            raise RunInterrupted(self.signum)
        self._armed = True
        try:
            yield
        finally:
            self._armed = False

    @contextlib.contextmanager
    def polled(self) -> Iterator[Callable[[], None]]:
        """Inside this block (within :meth:`armed`) a stop signal is only noted; the block
        calls the check it gets, which raises :class:`RunInterrupted` once one came, where
        that is safe. An exception raised from the handler can land between a library's lock
        acquire and its ``try`` (subprocess's ``Popen.poll`` and its waitpid lock): the lock
        stays held and the teardown's ``wait`` hangs (seen once in CI: no output for 60 s
        after SIGTERM)."""
        was = self._armed
        self._armed = False
        try:
            yield self.check
        finally:
            self._armed = was

    def check(self) -> None:
        """Raise :class:`RunInterrupted` if a stop signal came."""
        if self.signum is not None:
            raise RunInterrupted(self.signum)

    @contextlib.contextmanager
    def installed(self) -> Iterator[StopSignals]:
        """The handlers in place (main thread only; elsewhere nothing is installed), the
        previous ones restored on the way out."""
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        previous = {s: signal.signal(s, self._handler) for s in STOP_SIGNALS}
        try:
            yield self
        finally:
            for s, handler in previous.items():
                signal.signal(s, handler)
