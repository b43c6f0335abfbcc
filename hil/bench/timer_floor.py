"""The machine's own timer floor: how late a bare 1 ms sleep wakes up.

A child process does nothing but ``time.sleep(0.001)`` in a loop while an ``espsim run`` goes on
beside it (:func:`sleep_loop`), so it sees the same scheduler and load as the ESP's process; its
wake-ups inside the run's bus-log window are its lateness samples (:func:`lateness_in_window`).
A process woken on time can send its frames on time: the floor is what the ESP's transmit
jitter is judged against (:mod:`espsim.hil.bench.targets`)."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field

from espsim.hil.bench.report import TimerFloor
from espsim.hil.bench.stats import stats

SLEEP_S = 0.001
"""The sleep requested on each pass (s)."""

_CHILD = r"""
import json, sys, threading, time
sleep_s = float(sys.argv[1])
stop = threading.Event()
def wait_for_eof():
    sys.stdin.read()
    stop.set()
threading.Thread(target=wait_for_eof, daemon=True).start()
wakes, elapsed = [], []
print("ready", flush=True)
while not stop.is_set():
    start = time.perf_counter()
    time.sleep(sleep_s)
    elapsed.append(time.perf_counter() - start)
    wakes.append(time.time())
print(json.dumps({"wakes": wakes, "elapsed": elapsed}), flush=True)
"""


@dataclass
class SleepLoop:
    """What the sleep loop saw: each wake-up's wall-clock time (s since the epoch, the bus
    log's clock) and the time each sleep took (s, monotonic clock)."""

    wakes_s: list[float] = field(default_factory=list)
    elapsed_s: list[float] = field(default_factory=list)


@contextmanager
def sleep_loop(sleep_s: float = SLEEP_S) -> Iterator[SleepLoop]:
    """A child process sleeping ``sleep_s`` in a loop for as long as the ``with`` block runs;
    the yielded :class:`SleepLoop` is filled when the block ends."""
    child = subprocess.Popen(
        [sys.executable, "-c", _CHILD, repr(sleep_s)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert child.stdout is not None
    child.stdout.readline()  # "ready": looping
    loop = SleepLoop()
    try:
        yield loop
    finally:
        out, _ = child.communicate(timeout=60)  # closes its stdin: it stops and reports
    if child.returncode != 0:
        raise RuntimeError(f"the sleep loop exited with code {child.returncode}")
    seen = json.loads(out)
    loop.wakes_s.extend(seen["wakes"])
    loop.elapsed_s.extend(seen["elapsed"])


def lateness_in_window(
    loop: SleepLoop, start_s: float, end_s: float, sleep_s: float = SLEEP_S
) -> list[float]:
    """Lateness (s: time slept minus ``sleep_s``) of the wake-ups from ``start_s`` to
    ``end_s`` (s since the epoch, e.g. a run's first and last frame)."""
    return [
        elapsed - sleep_s
        for wake, elapsed in zip(loop.wakes_s, loop.elapsed_s, strict=True)
        if start_s <= wake <= end_s
    ]


def timer_floor(
    lateness_per_run_s: Sequence[Sequence[float]], sleep_s: float = SLEEP_S
) -> TimerFloor:
    """The floor over runs: lateness pooled (ms) and each run's p99 (ms)."""
    return {
        "sleep_ms": sleep_s * 1000.0,
        "lateness_ms": stats([x for run in lateness_per_run_s for x in run], 1000.0),
        "lateness_p99_per_run_ms": [stats(run, 1000.0)["p99"] for run in lateness_per_run_s],
    }
