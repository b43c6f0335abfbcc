"""Recording inside the bus server: every frame it delivers on one channel, to a python-can
writer (``espsim bus --record FILE``). No client socket, no thread: the server's own loop
writes each frame as it hands it to the clients, with the same timestamp."""

from __future__ import annotations

import can


class FrameTap:
    """A :class:`~espsim.hil.bus.server.BusServer` tap: frames on ``channel`` to ``writer``."""

    def __init__(self, channel: str, writer: can.Listener) -> None:
        self.channel = channel
        self.writer = writer
        self.frames = 0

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

    def stop(self) -> None:
        """Flush and close the writer (after the server has stopped)."""
        self.writer.stop()
