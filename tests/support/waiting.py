"""Waiting on conditions, not for fixed times: a test goes on as soon as what it needs is true,
and fails with a clear message when it does not become true in a generous time."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import IO, TypeVar

T = TypeVar("T")

POLL_S = 0.005


def wait_until(condition: Callable[[], T], timeout: float, what: str) -> T:
    """Poll ``condition`` until it returns something true (which is returned); after
    ``timeout`` s, fail naming ``what`` was waited for."""
    deadline = time.monotonic() + timeout
    while True:
        result = condition()
        if result:
            return result
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout:g} s: {what}")
        time.sleep(POLL_S)


class Lines:
    """The lines a child writes to a pipe, read by a thread as they come."""

    def __init__(self, stream: IO[str]) -> None:
        self.lines: list[str] = []
        self._changed = threading.Condition()
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream: IO[str]) -> None:
        for line in stream:
            with self._changed:
                self.lines.append(line.rstrip("\n"))
                self._changed.notify_all()

    def wait_for(self, match: Callable[[str], bool], timeout: float, what: str) -> str:
        """The first line (seen or to come) for which ``match`` holds."""
        deadline = time.monotonic() + timeout
        with self._changed:
            while True:
                found = next((line for line in self.lines if match(line)), None)
                if found is not None:
                    return found
                left = deadline - time.monotonic()
                if left <= 0 or not self._thread.is_alive():  # out of time, or the pipe closed
                    raise AssertionError(f"not within {timeout:g} s: {what}; got {self.lines}")
                self._changed.wait(left)

    def latest(self, match: Callable[[str], bool]) -> str | None:
        """The last line so far for which ``match`` holds."""
        with self._changed:
            return next((line for line in reversed(self.lines) if match(line)), None)
