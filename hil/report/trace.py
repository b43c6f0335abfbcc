"""Decoded CAN traffic as time series: every accepted frame, per message, as numpy arrays."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import can
import numpy as np

from espsim.dbc import Codec, MessageStatus, Receiver


class Trace:
    """Listens to frames (``on_frame``) and keeps the accepted ones' values, per message.

    Its own codec receiver checks every frame, so its counts show what a listener on the bus
    saw: frames per message, lost frames (counter gaps), E2E errors, unknown IDs. Frames are
    only queued while a run goes on (a closed loop should not pay for its recorder) and are
    checked and decoded, in order, the first time anything is read.
    """

    def __init__(self, codec: Codec) -> None:
        self.codec = codec
        self._rx = codec.receiver()
        self._times: dict[str, list[float]] = {}
        self._values: dict[str, list[dict[str, float]]] = {}
        self._pending: deque[tuple[can.Message, float]] = deque()
        """Frames not yet checked (a deque: a recorder thread may append while it is read)."""

    def on_frame(self, msg: can.Message, now: float) -> None:
        """Queue one frame received at ``now`` (decoded on the next read)."""
        self._pending.append((msg, now))

    @property
    def rx(self) -> Receiver:
        """The trace's receiver, with every queued frame checked."""
        self._decode_pending()
        return self._rx

    def _decode_pending(self) -> None:
        pending = self._pending
        rx, by_id = self._rx, self.codec.network.by_frame_id
        times, values = self._times, self._values
        while pending:
            msg, now = pending.popleft()
            status = rx.receive(msg, now)
            if status is not None and status.usable:
                spec = by_id(msg.arbitration_id, msg.is_extended_id)
                assert spec is not None
                times.setdefault(spec.name, []).append(now)
                values.setdefault(spec.name, []).append(rx[spec.name].values)

    def extend(self, frames: Iterable[can.Message]) -> None:
        """Add frames (for example read from a log) with their own timestamps."""
        for msg in frames:
            self.on_frame(msg, msg.timestamp)

    @property
    def start(self) -> float:
        """Time of the first accepted frame (0 before any)."""
        self._decode_pending()
        firsts = [times[0] for times in self._times.values() if times]
        return min(firsts) if firsts else 0.0

    def times(self, message: str) -> np.ndarray:
        self._decode_pending()
        return np.asarray(self._times.get(message, []), dtype=float)

    def signal(self, message: str, signal: str) -> tuple[np.ndarray, np.ndarray]:
        """(times, values) of one signal; empty arrays when nothing was accepted."""
        self.codec.network.message(message).cantools_message.get_signal_by_name(signal)
        self._decode_pending()
        values = self._values.get(message, [])
        return self.times(message), np.asarray([v[signal] for v in values], dtype=float)

    def last(self, message: str, signal: str) -> tuple[float, float] | None:
        """(time, value) of the latest accepted value of one signal; None before any."""
        self.codec.network.message(message).cantools_message.get_signal_by_name(signal)
        self._decode_pending()
        values = self._values.get(message)
        if not values:
            return None
        return self._times[message][-1], float(values[-1][signal])

    def counts(self) -> dict[str, dict[str, int]]:
        """Per message: frames accepted, frames lost (counter gaps) and rejected."""
        return receiver_counts(self.rx)  # decodes what is pending


def receiver_counts(rx: Receiver) -> dict[str, dict[str, int]]:
    """Per message of ``rx``: frames accepted, lost (counter gaps) and rejected (not usable,
    timeouts aside)."""
    out = {}
    for state in rx:
        counts = state.counts
        accepted = sum(n for s, n in counts.items() if s.usable)
        rejected = sum(
            n for s, n in counts.items() if not s.usable and s is not MessageStatus.TIMEOUT
        )
        out[state.name] = {"received": accepted, "lost": state.lost_frames, "rejected": rejected}
    return out


TRUTH_FIELDS = (
    "t",
    "x",
    "y",
    "psi",
    "vx",
    "vy",
    "r",
    "ax",
    "ay",
    "beta",
    "p_fl",
    "p_fr",
    "p_rl",
    "p_rr",
    "swa",
)


class TruthTrace:
    """What the plant really did (not on the bus): sampled every ``every`` plant steps."""

    def __init__(self, every: int = 10) -> None:
        self.every = every
        self._rows: list[tuple[float, ...]] = []
        self._n = 0

    def record(self, t: float, state: Any, inputs: Any, swa_deg: float) -> None:
        self._n += 1
        if self._n % self.every:
            return
        self._append(t, state, inputs, swa_deg)

    def step_hook(self, swa_deg: Callable[[], float]) -> Callable[[float, Any, Any], None]:
        """A plant step hook that records (t, state, inputs, ``swa_deg()``) as :meth:`record`
        does, compiled; ``swa_deg`` is read only for the kept steps."""

        def hook(t: float, state: Any, inputs: Any) -> None:
            self._n += 1
            if self._n % self.every:
                return
            self._append(t, state, inputs, swa_deg())

        return hook

    def _append(self, t: float, state: Any, inputs: Any, swa_deg: float) -> None:
        p = inputs.brake_bar
        self._rows.append(
            (
                t,
                state.x,
                state.y,
                state.psi,
                state.vx,
                state.vy,
                state.r,
                state.ax,
                state.ay,
                state.side_slip,
                p[0],
                p[1],
                p[2],
                p[3],
                swa_deg,
            )
        )

    def array(self, name: str) -> np.ndarray:
        i = TRUTH_FIELDS.index(name)
        return np.asarray([row[i] for row in self._rows], dtype=float)

    def save(self, path: str | Path) -> None:
        arrays: dict[str, Any] = {k: self.array(k) for k in TRUTH_FIELDS}
        np.savez_compressed(path, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> TruthTrace:
        data = np.load(path)
        trace = cls(every=1)
        columns = [data[k] for k in TRUTH_FIELDS]
        trace._rows = [tuple(float(c[i]) for c in columns) for i in range(len(columns[0]))]
        return trace

    def __len__(self) -> int:
        return len(self._rows)
