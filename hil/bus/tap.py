"""Recording inside the bus server: every frame it delivers on one channel, to a python-can
writer (``espsim bus --record FILE``). No client socket, no thread: the server's own loop
writes each frame as it hands it to the clients, with the same timestamp. The file is flushed
every :data:`FLUSH_S` of frame time, so a server killed with SIGKILL leaves a log of whole lines
missing at most the last ``FLUSH_S``. A write that fails (a full disk) ends the recording:
:attr:`FrameTap.error` says why and ``on_failure`` is called (``espsim bus`` then stops with
exit 1), instead of failing every round of the server."""

from __future__ import annotations

from collections.abc import Callable

import can

FLUSH_S = 0.02
"""s of frame time between two flushes of the writer's file (a SIGKILL loses at most this)."""


class FrameTap:
    """A :class:`~espsim.hil.bus.server.BusServer` tap: frames on ``channel`` to ``writer``."""

    def __init__(
        self, channel: str, writer: can.Listener, on_failure: Callable[[], None] | None = None
    ) -> None:
        self.channel = channel
        self.writer = writer
        self.frames = 0
        self.error: str | None = None
        self._on_failure = on_failure
        self._flushed: float | None = None
        """Frame time (s) of the last flush."""

    def __call__(
        self, channel: str, arbitration_id: int, extended: bool, data: bytes, stamp: float
    ) -> None:
        if channel != self.channel or self.error is not None:
            return
        msg = can.Message(
            timestamp=stamp,
            arbitration_id=arbitration_id,
            is_extended_id=extended,
            data=data,
            channel=channel,
        )
        try:
            self.writer.on_message_received(msg)
        except OSError as exc:
            self._failed(exc)
            return
        self.frames += 1
        if self._flushed is None or stamp - self._flushed >= FLUSH_S:
            self._flushed = stamp
            file = getattr(self.writer, "file", None)  # python-can's file writers have one
            if file is not None:
                try:
                    file.flush()
                except OSError as exc:
                    self._failed(exc)

    def _failed(self, exc: OSError) -> None:
        self.error = f"cannot write the recording: {exc.strerror or exc}"
        if self._on_failure is not None:
            self._on_failure()

    def stop(self) -> None:
        """Flush and close the writer (after the server has stopped)."""
        try:
            self.writer.stop()
        except OSError as exc:
            if self.error is None:
                self._failed(exc)
