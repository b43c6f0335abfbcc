"""Recording inside the bus server: every frame it delivers on one channel, to a python-can
writer (``espsim bus --record FILE``). No client socket, no thread: the server's own loop
writes each frame as it hands it to the clients, with the same timestamp. The file is flushed
every :data:`FLUSH_S` of frame time, so a server killed with SIGKILL leaves a log of whole lines
missing at most the last ``FLUSH_S``."""

from __future__ import annotations

import can

FLUSH_S = 0.02
"""s of frame time between two flushes of the writer's file (a SIGKILL loses at most this)."""


class FrameTap:
    """A :class:`~espsim.hil.bus.server.BusServer` tap: frames on ``channel`` to ``writer``."""

    def __init__(self, channel: str, writer: can.Listener) -> None:
        self.channel = channel
        self.writer = writer
        self.frames = 0
        self._flushed: float | None = None
        """Frame time (s) of the last flush."""

    def __call__(
        self, channel: str, arbitration_id: int, extended: bool, data: bytes, stamp: float
    ) -> None:
        if channel != self.channel:
            return
        self.frames += 1
        self.writer.on_message_received(
            can.Message(
                timestamp=stamp,
                arbitration_id=arbitration_id,
                is_extended_id=extended,
                data=data,
                channel=channel,
            )
        )
        if self._flushed is None or stamp - self._flushed >= FLUSH_S:
            self._flushed = stamp
            file = getattr(self.writer, "file", None)  # python-can's file writers have one
            if file is not None:
                file.flush()

    def stop(self) -> None:
        """Flush and close the writer (after the server has stopped)."""
        self.writer.stop()
