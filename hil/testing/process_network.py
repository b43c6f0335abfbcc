"""espsim's bus server, plant and ECU as separate processes on one channel, for process faults.

Each of ``bus``, ``plant`` and ``ecu`` is an ``espsim`` command in its own process, as a user
starts them (``espsim bus``, ``espsim plant``, ``espsim ecu``). A listener thread on the channel
keeps every frame with the time the bus server stamped it (kernel receive time, s since the
epoch): figures are measured on those times, not on this process's clock. :meth:`kill` (SIGKILL),
:meth:`pause` (SIGSTOP), :meth:`resume` (SIGCONT) and :meth:`restart` act on one process by
name. The ECU writes its summary (``--summary``) at each exit: ``ecu-1.json``, ``ecu-2.json``...
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can

from espsim.hil.loop.processes import Child, bus_arguments
from espsim.hil.testing.fault_timing import Frame

NAMES = ("bus", "plant", "ecu")
READY = {
    "bus": "espsim bus listening on ",
    "plant": "espsim plant ready",
    "ecu": "espsim ecu ready",
}


@dataclass
class NetworkConfig:
    """What runs: the plant's scenario and vehicle, the ECU's calibration, the bus model's
    ``bitrate`` (bit/s; None: no model) and the plant's simulated ``duration_s`` (s; it holds
    the car on the bus afterwards)."""

    scenario: str = "sine-with-dwell"
    vehicle: str = "article"
    calibration: str = "article"
    bitrate: int | None = None
    duration_s: float = 60.0
    seed: int = 0
    channel: str = "vcan0"
    stats_interval_s: float = 0.1
    ecu_args: tuple[str, ...] = ()
    """More options of ``espsim ecu`` (e.g. ``--dtc-file``)."""
    log: Path | None = None
    """Where ``python -m can.logger`` records the channel, started before the nodes (so it
    sees every frame the bus carries); None: no logger."""
    """s between two statistics lines of the bus server (:meth:`ProcessNetwork.bus_stats`)."""


class ProcessNetwork:
    """``espsim bus``, ``espsim plant`` and ``espsim ecu`` on one channel, and a listener."""

    def __init__(self, work: Path, config: NetworkConfig | None = None) -> None:
        self.work = work
        self.config = config or NetworkConfig()
        self.children: dict[str, Child] = {}
        self.starts: dict[str, int] = dict.fromkeys(NAMES, 0)
        self.frames: list[Frame] = []
        """Every frame the listener got: (bus time s, identifier, data)."""
        self.listener_error: str | None = None
        """Why the listener stopped before :meth:`stop` (the bus went away), else None."""
        self.bus_kwargs: dict[str, Any] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._stats: dict[str, Any] | None = None
        self._listening = threading.Event()

    # -- lifecycle -------------------------------------------------------------------------
    def start(self) -> ProcessNetwork:
        """The bus server, the listener, the plant (it starts its scenario on the first brake
        request) and the ECU; returns when both nodes said they are ready."""
        cfg = self.config
        model = ["--bitrate", str(cfg.bitrate)] if cfg.bitrate else []
        stats = ["--stats-interval", repr(cfg.stats_interval_s)]
        bus = self._spawn("bus", ["bus", "--port", "0", *model, *stats])
        line = bus.wait_line(READY["bus"])
        threading.Thread(target=self._read_stats, args=(bus,), daemon=True).start()
        host, port = line.split(" on ", 1)[1].split(",")[0].rsplit(":", 1)
        self.bus_kwargs = {
            "interface": "socketcand",
            "channel": cfg.channel,
            "host": host,
            "port": int(port),
        }
        self._thread = threading.Thread(target=self._listen, name="espsim-listener", daemon=True)
        self._thread.start()
        if not self._listening.wait(30.0):
            raise AssertionError(f"the listener did not connect: {self.listener_error}")
        if cfg.log is not None:
            self.start_logger(cfg.log)
        self.start_node("plant")
        self.start_node("ecu")
        return self

    def start_node(self, name: str) -> Child:
        """Start ``plant`` or ``ecu`` (again) and wait until it is ready."""
        cfg = self.config
        if name == "plant":
            args = [
                "plant",
                *("--scenario", cfg.scenario, "--vehicle", cfg.vehicle),
                *("--seed", str(cfg.seed), "--duration", repr(cfg.duration_s)),
                *("--hold", "--start-on", "ESP_BrakeRequest"),
            ]
        elif name == "ecu":
            summary = self.work / f"ecu-{self.starts['ecu'] + 1}.json"
            args = ["ecu", "--calibration", cfg.calibration, "--summary", str(summary)]
            args += cfg.ecu_args
        else:
            raise ValueError(f"start_node takes 'plant' or 'ecu', not {name!r}")
        child = self._spawn(name, [*args, *bus_arguments(self.bus_kwargs)])
        child.wait_line(READY[name])
        return child

    def _spawn(self, name: str, args: list[str]) -> Child:
        old = self.children.get(name)
        if old is not None:
            old.stop()
        self.starts[name] += 1
        child = Child(name, args, self.work)
        self.children[name] = child
        return child

    def stop(self) -> dict[str, int | None]:
        """SIGTERM every process (ECU, plant, then the bus server) and the listener; their exit
        codes by name (a killed process: minus its signal)."""
        codes = {}
        for name in ("logger", "babbler", "ecu", "plant", "bus"):
            child = self.children.get(name)
            if child is not None:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(child.proc.pid, signal.SIGCONT)  # a paused one must hear SIGTERM
                codes[name] = child.stop()
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
        return codes

    def __enter__(self) -> ProcessNetwork:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- faults ----------------------------------------------------------------------------
    def signal(self, name: str, sig: signal.Signals) -> float:
        """Send ``sig`` to process ``name``; returns when (s since the epoch, the bus's clock)."""
        at = time.time()
        os.kill(self.children[name].proc.pid, sig)
        return at

    def kill(self, name: str) -> float:
        """SIGKILL ``name`` (and reap it); returns when (epoch s)."""
        at = self.signal(name, signal.SIGKILL)
        self.children[name].proc.wait(10.0)
        return at

    def pause(self, name: str) -> float:
        """SIGSTOP ``name``; returns when (epoch s)."""
        return self.signal(name, signal.SIGSTOP)

    def resume(self, name: str) -> float:
        """SIGCONT ``name``; returns when (epoch s)."""
        return self.signal(name, signal.SIGCONT)

    def restart(self, name: str) -> float:
        """Start ``plant`` or ``ecu`` again (after a kill); returns when it was ready (epoch s)."""
        self.start_node(name)
        return time.time()

    # -- what the bus carried --------------------------------------------------------------
    def _listen(self) -> None:
        try:
            with can.Bus(**self.bus_kwargs) as bus:
                self._listening.set()
                while not self._stop.is_set():
                    msg = bus.recv(0.05)
                    if msg is not None and not msg.is_error_frame:
                        with self._lock:
                            self.frames.append(
                                Frame(msg.timestamp, msg.arbitration_id, bytes(msg.data))
                            )
        except (can.CanError, OSError) as exc:
            self.listener_error = f"{type(exc).__name__}: {exc}"

    def _read_stats(self, bus: Child) -> None:
        assert bus.proc.stdout is not None
        with contextlib.suppress(ValueError, OSError):  # closed by Child.stop
            for line in bus.proc.stdout:
                if line.startswith("{"):
                    self._stats = json.loads(line)

    def bus_stats(self) -> dict[str, Any] | None:
        """The bus server's latest statistics line (``espsim bus --stats-interval``)."""
        return self._stats

    def start_logger(self, path: Path) -> Child:
        """``python -m can.logger`` on the channel, writing ``path``; returns once connected
        (stop it with SIGINT to flush the file)."""
        argv = [sys.executable, "-u", "-m", "can.logger", *bus_arguments(self.bus_kwargs)]
        logger = Child("logger", [], self.work, argv=[*argv, "-f", str(path)])
        self.children["logger"] = logger
        deadline = time.monotonic() + 30.0
        while "Connected to" not in self.stderr("logger"):
            if logger.proc.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(f"can.logger did not connect: {self.stderr('logger')}")
            time.sleep(0.01)
        return logger

    def start_babbler(
        self, frame_id: int, rate_hz: float, duration_s: float, burst: int = 0
    ) -> Child:
        """A babbling node (:mod:`espsim.hil.testing.babbler`) flooding ``frame_id`` at
        ``rate_hz`` (frames/s) for ``duration_s`` (s) after ``burst`` frames at once, as its
        own process; its stdout (the stderr file) says ``babbled N frames`` at the end."""
        argv = [sys.executable, "-u", "-m", "espsim.hil.testing.babbler"]
        flood = ["--id", hex(frame_id), "--rate", repr(rate_hz), "--duration", repr(duration_s)]
        flood += ["--burst", str(burst)]
        babbler = Child(
            "babbler", [], self.work, argv=[*argv, *flood, *bus_arguments(self.bus_kwargs)]
        )
        self.children["babbler"] = babbler
        return babbler

    def snapshot(self) -> list[Frame]:
        """The frames so far (a copy)."""
        with self._lock:
            return list(self.frames)

    def wait_for(self, condition: Callable[[list[Frame]], Any], timeout: float, what: str) -> Any:
        """Poll ``condition(frames)`` every 5 ms until it is true (returned); a process that
        died or ``timeout`` s passing fails, naming ``what``."""
        deadline = time.monotonic() + timeout
        while True:
            result = condition(self.snapshot())
            if result:
                return result
            if time.monotonic() > deadline:
                raise AssertionError(f"not within {timeout:g} s: {what}")
            time.sleep(0.005)

    def ecu_summary(self, start: int) -> dict[str, Any]:
        """The summary the ``start``-th ECU process (1, 2, ...) wrote when it stopped."""
        data: dict[str, Any] = json.loads((self.work / f"ecu-{start}.json").read_text())
        return data

    def stderr(self, name: str) -> str:
        """What process ``name`` wrote to stderr (all its starts)."""
        path = self.work / f"{name}.stderr.txt"
        return path.read_text(errors="replace") if path.exists() else ""
