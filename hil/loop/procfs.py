"""Linux /proc, read for process supervision checks: children of a process and their state."""

from __future__ import annotations

import os
from pathlib import Path


def process_state(pid: int) -> str | None:
    """The state letter of process ``pid`` (``R``, ``S``, ``Z`` = zombie, ...); None if gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()[0]  # the command name in (...) may hold spaces


def child_processes(pid: int) -> dict[int, str]:
    """The children of process ``pid``: their pid and state letter (zombies included)."""
    out = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            fields = stat.rsplit(")", 1)[1].split()
            if int(fields[1]) == pid:
                out[int(entry)] = fields[0]
    return out


def command_line(pid: int) -> str:
    """The command line of process ``pid``, arguments separated by spaces ("" if gone)."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def rss_mb(pid: int) -> float | None:
    """The resident set size of process ``pid`` now (``VmRSS``), MB (10⁶ bytes); None if gone."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    for line in status.splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024 / 1e6
    return None


class RssWatch:
    """The RSS of a few processes (name → pid) at the start, the end and at most, MB."""

    def __init__(self, pids: dict[str, int]) -> None:
        self.pids = dict(pids)
        self.start: dict[str, float] = {}
        self.end: dict[str, float] = {}
        self.max: dict[str, float] = {}

    def sample(self, *, first: bool = False, last: bool = False) -> None:
        """Read every process's RSS now; ``first``/``last`` keep it as the start/end."""
        for name, pid in self.pids.items():
            rss = rss_mb(pid)
            if rss is None:
                continue
            if first or name not in self.start:
                self.start[name] = rss
            if last:
                self.end[name] = rss
            self.max[name] = max(self.max.get(name, 0.0), rss)

    def report(self) -> dict[str, dict[str, float]]:
        """Per process ``{"start", "end", "max", "growth_pct"}`` (MB, MB, MB, %)."""
        out = {}
        for name, start in self.start.items():
            end = self.end.get(name, start)
            out[name] = {
                "start": round(start, 2),
                "end": round(end, 2),
                "max": round(self.max.get(name, end), 2),
                "growth_pct": round(100.0 * (end - start) / start, 2) if start else 0.0,
            }
        return out
