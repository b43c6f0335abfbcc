"""The codec every node uses: one network, transmitters and receivers made from it."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from espsim.dbc.network import load_network
from espsim.dbc.receive import Receiver
from espsim.dbc.transmit import Transmitter


class Codec:
    """The E2E-protected codec for a DBC (by default the packaged ``dbc/esp.dbc``).

    One ``Codec`` per process is enough; each node makes its own :class:`Transmitter`
    (alive counters) and :class:`Receiver` (per-message state).
    """

    def __init__(self, path: str | Path | None = None) -> None:
        self.network = load_network(path)

    def transmitter(self) -> Transmitter:
        """A new transmitter; its counters start at 0."""
        return Transmitter(self.network)

    def receiver(self, timeouts: Mapping[str, float] | None = None) -> Receiver:
        """A new receiver; ``timeouts`` overrides the 3-cycle default per message (s)."""
        return Receiver(self.network, timeouts)
