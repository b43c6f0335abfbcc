"""Seeded random CAN frames for the fuzz tests, and the volume settings they share.

A hypothesis example draws a seed and the weights of the frame kinds; :class:`FrameSource`
then makes a batch of frames from ``random.Random(seed)``: far cheaper than drawing every
frame through hypothesis, and still reproducible from the failing example. The kinds:

- ``random_id``: any 11-bit or 29-bit identifier, DLC 0..8, random bytes;
- ``garbage``: a network ID with random bytes of the right length (a CRC reject, mostly);
- ``wrong_length``: a network ID with 0..8 bytes, a DLC field of 9..15 or a CAN FD length;
- ``error`` and ``remote`` frames;
- ``e2e_raw``: correct CRC and counter, every signal a random raw value (all its bits:
  out-of-range values too), so the decode and range checks are reached;
- ``e2e_in_range``: correct CRC and counter, every signal in its DBC range (accepted);
- ``counter_jump``: correct CRC, a random counter (repeats, losses, wrong sequences).

``ESPSIM_FUZZ_SCALE`` (an integer, default 1) multiplies the examples of every fuzz test:
``ESPSIM_FUZZ_SCALE=10 pytest -m fuzz`` tries ten times as many frames.
"""

from __future__ import annotations

import os
import random
from dataclasses import dataclass, field

import can
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from espsim.dbc import Codec
from espsim.dbc.spec import MessageSpec, SignalSpec

SCALE = max(1, int(os.environ.get("ESPSIM_FUZZ_SCALE", "1")))
EXAMPLES = 200 * SCALE
"""Hypothesis examples per receive path (each a batch of :data:`BATCH` frames)."""
BATCH = 500
FRAMES_PER_PATH = 100_000
"""The least number of frames every receive path is given in the normal suite."""

FUZZ_SETTINGS = settings(
    max_examples=EXAMPLES,
    derandomize=True,  # the same examples on every run: seeded
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

KINDS = (
    "random_id",
    "garbage",
    "wrong_length",
    "error",
    "remote",
    "e2e_raw",
    "e2e_in_range",
    "counter_jump",
)
weights = st.lists(st.integers(0, 10), min_size=len(KINDS), max_size=len(KINDS)).map(
    lambda w: [x + (1 if i >= len(KINDS) - 3 else 0) for i, x in enumerate(w)]
)
"""Weights of :data:`KINDS` per batch (the three E2E-valid kinds are never switched off)."""
seeds = st.integers(0, 2**32 - 1)

FD_LENGTHS = (12, 16, 20, 24, 32, 48, 64)


@dataclass
class Tally:
    """Frames a fuzz test offered and examples it ran (for its volume assertion)."""

    frames: int = 0
    examples: int = 0
    by_kind: dict[str, int] = field(default_factory=lambda: dict.fromkeys(KINDS, 0))
    seen: dict[str, int] = field(default_factory=dict)
    """What the path did with them (verdicts, states...): to show the fuzzing goes deep."""

    def see(self, what: str, n: int = 1) -> None:
        self.seen[what] = self.seen.get(what, 0) + n


def _in_range(sig: SignalSpec, rng: random.Random) -> int:
    lo = round((sig.minimum - sig.offset) / sig.scale)
    hi = round((sig.maximum - sig.offset) / sig.scale)
    lo, hi = max(min(lo, hi), sig.raw_min), min(max(lo, hi), sig.raw_max)
    return rng.randint(lo, hi)


class FrameSource:
    """Random frames for the messages ``names`` (the receive path's inputs), by kind."""

    def __init__(
        self, codec: Codec, names: list[str], rng: random.Random, kind_weights: list[int]
    ) -> None:
        self.rng = rng
        self.tx = codec.transmitter()
        self.specs: list[MessageSpec] = [codec.network.message(n) for n in names]
        self.known_ids = [s.frame_id for s in codec.network.messages]
        self.kinds = KINDS
        self.weights = kind_weights

    def batch(self, n: int, tally: Tally) -> list[can.Message]:
        kinds = self.rng.choices(self.kinds, self.weights, k=n)
        frames = []
        for kind in kinds:
            frames.append(getattr(self, kind)())
            tally.by_kind[kind] += 1
        tally.frames += n
        return frames

    # -- the kinds --------------------------------------------------------------------------
    def random_id(self) -> can.Message:
        rng = self.rng
        extended = rng.random() < 0.3
        ident = rng.getrandbits(29 if extended else 11)
        data = rng.randbytes(rng.randint(0, 8))
        return can.Message(arbitration_id=ident, is_extended_id=extended, data=data)

    def garbage(self) -> can.Message:
        spec = self.rng.choice(self.specs)
        return can.Message(
            arbitration_id=spec.frame_id,
            is_extended_id=self.rng.random() < 0.05,  # the same number as an extended ID
            data=self.rng.randbytes(spec.length),
        )

    def wrong_length(self) -> can.Message:
        rng = self.rng
        spec = rng.choice(self.specs)
        pick = rng.random()
        if pick < 0.5:
            length = rng.choice([n for n in range(9) if n != spec.length])
            return can.Message(arbitration_id=spec.frame_id, is_extended_id=False,
                               data=rng.randbytes(length))  # fmt: skip
        if pick < 0.75:  # a classic frame whose DLC field says 9..15 (8 bytes on the wire)
            return can.Message(arbitration_id=spec.frame_id, is_extended_id=False,
                               data=rng.randbytes(8), dlc=rng.randint(9, 15))  # fmt: skip
        length = rng.choice(FD_LENGTHS)
        return can.Message(arbitration_id=spec.frame_id, is_extended_id=False, is_fd=True,
                           data=rng.randbytes(length))  # fmt: skip

    def error(self) -> can.Message:
        return can.Message(
            arbitration_id=self.rng.choice(self.known_ids),
            is_error_frame=True,
            data=self.rng.randbytes(8),
        )

    def remote(self) -> can.Message:
        spec = self.rng.choice(self.specs)
        return can.Message(
            arbitration_id=spec.frame_id, is_remote_frame=True, dlc=spec.length, data=b""
        )

    def e2e_raw(self) -> can.Message:
        rng = self.rng
        spec = rng.choice(self.specs)
        raw = {
            s.name: rng.randint(s.raw_min, s.raw_max) if rng.random() < 0.3 else _in_range(s, rng)
            for s in spec.signals
        }
        return self.tx.encode_raw(spec.name, raw=raw)

    def e2e_in_range(self) -> can.Message:
        spec = self.rng.choice(self.specs)
        raw = {s.name: _in_range(s, self.rng) for s in spec.signals}
        return self.tx.encode_raw(spec.name, raw=raw)

    def counter_jump(self) -> can.Message:
        spec = self.rng.choice(self.specs)
        raw = {s.name: _in_range(s, self.rng) for s in spec.signals}
        counter = self.rng.randint(0, 15) if spec.e2e is not None else None
        return self.tx.encode_raw(spec.name, raw=raw, counter=counter)


_NOT_FRAMES = frozenset({"lost_frames", "timeout", "no new data", "e2e_invalid_entries"})


def offered(rx_summary: dict[str, object]) -> int:
    """Frames a receiver's summary accounts for: every verdict of every message (timeouts and
    E2E "no new data" checks are events, not frames; the state machine's entries into
    INVALID too), unknown IDs, error and remote frames."""
    total = 0
    messages = rx_summary["messages"]
    assert isinstance(messages, dict)
    for counts in messages.values():
        for verdict, n in counts.items():
            if type(n) is int and verdict not in _NOT_FRAMES:
                total += n
    unknown = rx_summary["unknown_frames"]
    assert isinstance(unknown, dict)
    total += sum(unknown.values())
    errors, remotes = rx_summary["error_frames"], rx_summary["remote_frames"]
    assert isinstance(errors, int) and isinstance(remotes, int)
    return total + errors + remotes
