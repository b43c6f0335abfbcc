"""What a test left behind: threads, child processes, virtual bus channels (the ``sil``
fixture's check after each test)."""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from espsim.hil.testing.sil import Sil

SETTLE_S = 1.0
"""s: how long threads and children may take to end after the rig stopped."""


def _children() -> set[int]:
    """This process's living (not zombie) children (none known without Linux's /proc)."""
    if not os.path.isdir("/proc"):
        return set()
    from espsim.hil.loop.procfs import child_processes

    return {pid for pid, state in child_processes(os.getpid()).items() if state != "Z"}


def _virtual_channels() -> set[str]:
    from can.interfaces import virtual

    return {str(c) for c in virtual.channels}


@dataclass(frozen=True)
class Before:
    """The threads and child processes that were there before the test."""

    threads: frozenset[threading.Thread] = field(
        default_factory=lambda: frozenset(threading.enumerate())
    )
    children: frozenset[int] = field(default_factory=lambda: frozenset(_children()))

    def left_behind(self, rig: Sil, settle_s: float = SETTLE_S) -> list[str]:
        """What the test left running, once a stopped ``rig`` had ``settle_s`` to end it."""
        deadline = time.monotonic() + settle_s
        while True:
            threads = [t for t in threading.enumerate() if t not in self.threads and t.is_alive()]
            children = _children() - self.children
            if not (threads or children) or time.monotonic() > deadline:
                break
            time.sleep(0.02)
        leaks = []
        if threads:
            leaks.append("threads " + ", ".join(t.name for t in threads))
        if children:
            leaks.append("child processes " + ", ".join(map(str, sorted(children))))
        channels = sorted(c for c in _virtual_channels() if c.startswith(rig.channel))
        leaks += rig.leftovers()
        if channels:
            leaks.append("virtual bus channels " + ", ".join(channels))
        return leaks
