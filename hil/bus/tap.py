"""Recording inside the bus server: every frame it delivers on one channel, to a python-can
writer (``espsim bus --record FILE``). No client socket, no thread: the server's own loop
writes each frame as it hands it to the clients, with the same timestamp. A write that fails
(a full disk) ends the recording: :attr:`FrameTap.error` says why and ``on_failure`` is called
(``espsim bus`` then stops with exit 1), instead of failing every round of the server."""

from __future__ import annotations

from collections.abc import Callable

import can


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
