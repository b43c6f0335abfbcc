"""An in-process CAN bus for lockstep runs: python-can's ``BusABC``, without the copies.

python-can's ``virtual`` bus deep-copies every frame for every receiver and goes through a
``queue.Queue`` (about 7 µs per frame here). Lockstep nodes never change a frame they received
(rules that alter one build a new ``can.Message``), so this bus hands the same object to every
other bus on the channel through a ``deque``. Like SocketCAN, a sender does not receive its own
frames. Every frame is still encoded and checked by the codec.

python-can's filters (``can_filters``, ``set_filters``) apply: with filters set, ``recv`` is
python-can's own, around :meth:`InProcessBus._recv_internal`, as in python-can's backends.
Without filters it takes the frame straight from the queue: going through ``BusABC.recv`` cost
16 % of a compiled 30 s lockstep run (CPU, median of 15 paired runs), for nothing to filter.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import can

_channels: dict[str, list[InProcessBus]] = {}


class InProcessBus(can.BusABC):
    """A python-can bus shared by every ``InProcessBus`` with the same ``channel``."""

    def __init__(self, channel: str, **kwargs: Any) -> None:
        super().__init__(channel=channel, **kwargs)
        self.channel_info = f"espsim in-process bus {channel}"
        self._channel = channel
        self._queue: deque[can.Message] = deque()
        self._peers = _channels.setdefault(channel, [])
        self._peers.append(self)
        self._open = True

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if not self._open:
            raise can.CanOperationError("the bus is shut down")
        for peer in self._peers:
            if peer is not self:
                peer._queue.append(msg)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """The next frame that passes the filters, or None at once (a lockstep bus never waits,
        whatever ``timeout``)."""
        if self._filters is None:  # the fast path: nothing to filter
            queue = self._queue
            return queue.popleft() if queue else None
        return super().recv(0.0)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        """The next queued frame that passes the filters, those before it that do not dropped;
        None when the queue runs out. Filtered here, so ``True``."""
        queue = self._queue
        while queue:
            msg = queue.popleft()
            if self._matches_filters(msg):
                return msg, True
        return None, True

    def shutdown(self) -> None:
        if self._open:
            self._open = False
            self._peers.remove(self)
            if not self._peers:
                _channels.pop(self._channel, None)
        super().shutdown()
