"""ISO-TP (ISO 15765-2) between an ECU node's bus and its UDS server: can-isotp, non-blocking.

The node hands every diagnostic frame to :meth:`UdsLink.on_frame` (its frame intake) and
calls :meth:`UdsLink.poll` after its own poll: the link runs can-isotp's
:class:`isotp.TransportLayerLogic` (no threads) by calling its ``process()``, gives each
complete request to :meth:`UdsServer.handle`, sends the response (flow control, multi-frame)
and the server's own due responses (:meth:`UdsServer.poll`). It works the same on vcan, the
bus server and the lockstep bus: frames go through the node's ``bus.send``.

Identifiers and padding come from the DBC: requests on ``DIAG_Request`` (0x713, physical)
and ``DIAG_Functional`` (0x7DF, ISO 15765-4's functional address: single frames only, as
ISO 15765-4 allows), responses on ``DIAG_Response`` (0x77D), every frame padded to 8 bytes
with the messages' ``DiagPadding`` attribute (0xCC).

Timing runs on the node's clock, not the wall clock: can-isotp's timers
(:class:`isotp.tools.Timer`, ``time.perf_counter_ns``) are replaced by :class:`ClockTimer`
reading the ``now`` of the last poll, so N_Bs / N_Cr timeouts and STmin follow the virtual
time of a lockstep run (deterministic) and the real time of a process alike.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable
from typing import Protocol

import can
import isotp
from isotp.tools import Timer

from espsim.dbc.spec import Network

log = logging.getLogger(__name__)

REQUEST = "DIAG_Request"
RESPONSE = "DIAG_Response"
FUNCTIONAL = "DIAG_Functional"
PADDING_ATTRIBUTE = "DiagPadding"
DEFAULT_PADDING = 0xCC
N_BS_MS = 1000
"""N_Bs / N_Cr: flow-control and consecutive-frame timeouts (ISO 15765-2's 1000 ms), ms."""


class ClockTimer(Timer):
    """can-isotp's timer on a clock the caller sets (s), not ``time.perf_counter_ns``."""

    def __init__(self, timeout: float, clock: Callable[[], float]) -> None:
        self._clock = clock
        super().__init__(timeout)

    def _now_ns(self) -> int:
        return int(self._clock() * 1e9)

    def start(self, timeout: float | None = None) -> None:
        if timeout is not None:
            self.set_timeout(timeout)
        self.start_time = self._now_ns()

    def elapsed(self) -> float:
        return self.elapsed_ns() / 1e9

    def elapsed_ns(self) -> int:
        return 0 if self.start_time is None else self._now_ns() - self.start_time


class ClockedTransport(isotp.TransportLayerLogic):
    """:class:`isotp.TransportLayerLogic` whose timers read ``clock`` (s)."""

    def __init__(
        self,
        clock: Callable[[], float],
        rxfn: Callable[[float], isotp.CanMessage | None],
        txfn: Callable[[isotp.CanMessage], None],
        address: isotp.Address,
        params: dict[str, object],
    ) -> None:
        self._clock = clock
        super().__init__(rxfn, txfn, address, params=params)
        self.timer_tx_stmin = ClockTimer(0, clock)
        self._start_rx_fc_timer()
        self._start_rx_cf_timer()
        self.timer_rx_fc.stop()
        self.timer_rx_cf.stop()

    def _start_rx_fc_timer(self) -> None:
        self.timer_rx_fc = ClockTimer(self.params.rx_flowcontrol_timeout / 1000, self._clock)
        self.timer_rx_fc.start()

    def _start_rx_cf_timer(self) -> None:
        self.timer_rx_cf = ClockTimer(self.params.rx_consecutive_frame_timeout / 1000, self._clock)
        self.timer_rx_cf.start()

    @property
    def idle(self) -> bool:
        """Nothing being received or sent, nothing queued."""
        return (
            self.rx_state == self.RxState.IDLE
            and self.tx_state == self.TxState.IDLE
            and self.tx_queue.empty()
        )


def padding(network: Network) -> int:
    """The ISO-TP padding byte the DBC gives the diagnostic messages (``DiagPadding``)."""
    attributes = network.message(RESPONSE).cantools_message.dbc
    if attributes is None or PADDING_ATTRIBUTE not in attributes.attributes:
        return DEFAULT_PADDING
    return int(attributes.attributes[PADDING_ATTRIBUTE].value)


def isotp_params(pad: int) -> dict[str, object]:
    """espsim's ISO-TP settings (both ends): classic CAN, 8-byte frames padded with ``pad``;
    as receiver STmin 0 and block size 0 (send every consecutive frame at once)."""
    return {
        "stmin": 0,
        "blocksize": 0,
        "tx_data_length": 8,
        "tx_data_min_length": 8,
        "tx_padding": pad,
        "rx_flowcontrol_timeout": N_BS_MS,
        "rx_consecutive_frame_timeout": N_BS_MS,
        "max_frame_size": 4095,
        "can_fd": False,
        "wftmax": 0,
    }


def to_can(msg: isotp.CanMessage, now: float) -> can.Message:
    return can.Message(
        arbitration_id=msg.arbitration_id,
        data=bytes(msg.data),
        is_extended_id=msg.is_extended_id,
        timestamp=now,
    )


class Server(Protocol):
    """What the link needs of :class:`~espsim.ecu.uds.server.UdsServer`."""

    def handle(self, request: bytes, now: float, *, functional: bool = False) -> bytes | None:
        """The response to one complete request at ``now``, or None."""

    def poll(self, now: float) -> list[bytes]:
        """Responses due at ``now`` without a request."""

    def flush(self, now: float) -> None:
        """Save what the non-volatile memory has not saved yet."""


class UdsLink:
    """The ECU's ISO-TP end for ``server``; frames out through ``send`` (the node's bus)."""

    def __init__(
        self,
        server: Server,
        network: Network,
        send: Callable[[can.Message], None],
    ) -> None:
        self.server = server
        self._send = send
        self.request_id = network.message(REQUEST).frame_id
        self.response_id = network.message(RESPONSE).frame_id
        self.functional_id = network.message(FUNCTIONAL).frame_id
        self.ids = frozenset({self.request_id, self.functional_id})
        """The identifiers the node hands to :meth:`on_frame`."""
        self.padding = padding(network)
        self._now = 0.0
        self._rx: deque[isotp.CanMessage] = deque()
        self._functional: deque[bytes] = deque()
        self._busy = False
        """can-isotp is receiving or sending (or has something queued): process it."""
        address = isotp.Address(
            isotp.AddressingMode.Normal_11bits, txid=self.response_id, rxid=self.request_id
        )
        self.stack = ClockedTransport(
            self._clock, self._rxfn, self._txfn, address, isotp_params(self.padding)
        )
        self.requests = 0
        self.responses = 0
        self.send_errors = 0

    def _clock(self) -> float:
        return self._now

    def _rxfn(self, timeout: float) -> isotp.CanMessage | None:
        return self._rx.popleft() if self._rx else None

    def _txfn(self, msg: isotp.CanMessage) -> None:
        try:
            self._send(to_can(msg, self._now))
        except can.CanError:
            self.send_errors += 1

    def on_frame(self, msg: can.Message) -> None:
        """Take one frame on a diagnostic request identifier (:attr:`ids`)."""
        if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
            return
        data = bytes(msg.data)
        if msg.arbitration_id == self.functional_id:
            # ISO 15765-4: functional requests are single frames (PCI 0x0L, 1 <= L <= 7)
            if data and data[0] >> 4 == 0 and 1 <= data[0] <= min(7, len(data) - 1):
                self._functional.append(data[1 : 1 + data[0]])
            return
        self._rx.append(
            isotp.CanMessage(arbitration_id=msg.arbitration_id, data=data, dlc=len(data))
        )

    def poll(self, now: float) -> None:
        """Run ISO-TP and the server at ``now`` (s); never blocks, never raises for a frame."""
        self._now = now
        server = self.server
        while self._functional:
            self._respond(server.handle(self._functional.popleft(), now, functional=True))
        stack = self.stack
        if self._rx or self._busy:  # idle polls skip can-isotp (1 µs a poll): ~0.6 µs here
            stack.process()
            while stack.available():
                request = stack.recv()
                if request is not None:
                    self.requests += 1
                    self._respond(server.handle(bytes(request), now))
            self._busy = not stack.idle
        for response in server.poll(now):
            self._respond(response)
        if self._busy:
            stack.process()  # the first frame of a response goes out in this poll
            self._busy = not stack.idle

    def close(self) -> None:
        """The ECU stops: the server saves its DTC memory (with a file)."""
        self.server.flush(self._now)

    def _respond(self, response: bytes | None) -> None:
        if response:
            self.responses += 1
            self.stack.send(response)
            self._busy = True
