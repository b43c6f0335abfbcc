"""``espsim run`` with separate OS processes: bus server, ECU, plant, supervised.

Start order: the bus server (unless a bus was given), the ECU, then the plant (whose clock
starts the scenario). This process records the bus. When the plant has finished, the ECU and
the server are stopped with SIGTERM and write their results. A child that dies early stops the
run: everything else is terminated and :class:`ChildDiedError` names the child, its exit code and
the end of its error output. Children die with this process (Linux ``PR_SET_PDEATHSIG``), so
even a killed supervisor leaves no orphans. SIGINT, SIGTERM and SIGHUP end the run early the
same orderly way (:mod:`espsim.hil.loop.interrupt`); the children run in sessions of their own,
so a terminal's signals reach only this process.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from espsim.dbc import Codec
from espsim.dbc.errors import EspsimError
from espsim.hil.bus.opening import low_latency
from espsim.hil.loop.child_args import bus_arguments as bus_arguments
from espsim.hil.loop.child_args import ecu_arguments as ecu_arguments
from espsim.hil.loop.child_args import plant_arguments as plant_arguments
from espsim.hil.loop.environment import plugin_environment
from espsim.hil.loop.interrupt import RunInterrupted, StopSignals
from espsim.hil.loop.procfs import RssWatch
from espsim.hil.loop.rig import EXTERNAL_ECU
from espsim.hil.loop.run import RunConfig, RunResult, evaluate
from espsim.hil.report.recorder import (
    LogWriteError,
    Recorder,
    close_log,
    open_log,
    recording,
    replay,
)
from espsim.hil.report.stream import StreamTrace
from espsim.hil.report.trace import Trace, TruthTrace

STARTUP_TIMEOUT_S = 30.0
STOP_TIMEOUT_S = 5.0


class ChildDiedError(EspsimError, RuntimeError):
    """A process of the run stopped before its time."""


ESPSIM_COMMAND = [
    sys.executable,
    *(["-P"] if sys.version_info >= (3, 11) else []),
    "-m",
    "espsim.hil.cli",
]
"""How to start ``espsim`` in a child process. ``-P``: not from the working directory, so a
run started inside a checkout uses the installed (compiled) espsim, not the checkout's
sources (Python 3.10 has no ``-P``)."""


def _die_with_parent() -> None:  # pragma: no cover - runs in the child
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


class Child:
    """One supervised process: its command, its stdout lines, its stderr in a file."""

    def __init__(
        self,
        name: str,
        args: list[str],
        work: Path,
        env: dict[str, str] | None = None,
        *,
        argv: list[str] | None = None,
        label: str | None = None,
    ) -> None:
        """``espsim ARGS``, or the command ``argv`` (own process group, stdout to stderr)."""
        self.name = name
        self.label = label or f"{name} process"
        self.stderr_path = work / f"{name}.stderr.txt"
        # appended: a restarted process keeps what the killed one wrote
        self._stderr: IO[bytes] = self.stderr_path.open("ab")
        self.started = time.monotonic()
        self.proc = subprocess.Popen(
            [*ESPSIM_COMMAND, *args] if argv is None else argv,
            stdout=subprocess.PIPE if argv is None else self._stderr,
            stderr=self._stderr,
            stdin=subprocess.DEVNULL,
            text=True,
            preexec_fn=_die_with_parent,
            env=env,
            # its own session: a terminal's Ctrl-C (or a hang-up) reaches only this process,
            # which stops the children in order (the server last, so it records every frame)
            start_new_session=True,
        )

    def line_waiter(self, prefix: str) -> threading.Event:
        """An event set when stdout shows a line starting with ``prefix``."""
        return self._watch(prefix)[0]

    def wait_line(self, prefix: str, timeout: float = STARTUP_TIMEOUT_S) -> str:
        """Read stdout until a line starting with ``prefix``; the child dying is an error."""
        seen, line = self._watch(prefix)
        if seen.wait(timeout):
            return line[0]
        if self.proc.poll() is not None:
            raise self.died()
        raise ChildDiedError(f"the {self.label} did not start within {timeout:g} s{self._tail()}")

    def _watch(self, prefix: str) -> tuple[threading.Event, list[str]]:
        """A reader thread on stdout: the event is set, and the line stored, when a line
        starting with ``prefix`` comes."""
        seen = threading.Event()
        found: list[str] = []

        def reader() -> None:
            assert self.proc.stdout is not None
            for line in self.proc.stdout:
                if line.startswith(prefix):
                    found.append(line.strip())
                    seen.set()
                    return

        threading.Thread(target=reader, daemon=True).start()
        return seen, found

    def died(self) -> ChildDiedError:
        code = self.proc.returncode
        how = (
            f"was killed by signal {-code}"
            if code is not None and code < 0
            else (f"exited with code {code}")
        )
        age = time.monotonic() - self.started
        return ChildDiedError(f"the {self.label} {how} after {age:.1f} s{self._tail()}")

    def _tail(self) -> str:
        try:  # the child writes the file itself; this process never does
            lines = self.stderr_path.read_text(errors="replace").strip().splitlines()
        except OSError:
            lines = []
        lines = [line for line in lines if line.strip()][-8:]
        return (":\n    " + "\n    ".join(lines)) if lines else ""

    def keep_stderr(self, log_path: Path | None) -> None:
        """Copy a non-empty stderr next to the run's log, as ``<log stem>.<child>.stderr.txt``."""
        if log_path is None or not self.stderr_path.exists():
            return
        text = self.stderr_path.read_bytes()
        # the bus server's closing counts are in the metrics already
        useful = [line for line in text.splitlines() if not line.startswith(b'{"final"')]
        if any(line.strip() for line in useful):
            target = log_path.with_name(f"{log_path.stem}.{self.name}.stderr.txt")
            target.write_bytes(text)

    def stop(self) -> int | None:
        """SIGTERM, then SIGKILL after a grace period; returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._stderr.close()
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        return self.proc.returncode


def _stop_all(children: list[Child], log_path: Path | None) -> None:
    """Stop every child still in ``children``, the last started first (idempotent)."""
    while children:
        child = children.pop()
        child.stop()
        with contextlib.suppress(OSError):  # a full disk: the run's own error says so
            child.keep_stderr(log_path)


def run_processes(
    cfg: RunConfig, bus: dict[str, Any] | None, signals: StopSignals | None = None
) -> RunResult:
    """Bus server (unless ``bus`` is given), ECU and plant as processes, in real time.

    With ``signals`` (installed by the caller) a stop signal ends the run early, as if the
    plant had finished: the children are stopped in order and the result says which signal
    (:attr:`RunResult.interrupted`). A log that cannot be written stops the run as well
    (:attr:`RunResult.error`). Either way the frames recorded so far are kept.
    """
    signals = signals or StopSignals()
    codec = Codec()
    streaming = cfg.scenario.kind.streaming  # a soak: bounded trace, no truth kept
    trace: Trace | StreamTrace = Trace(codec)
    if streaming:
        p = cfg.scenario.params
        trace = StreamTrace(codec, epoch_s=p.epoch_s, settle_s=p.settle_s)
    rss = RssWatch({"run": os.getpid()})
    children: list[Child] = []
    in_server = bus is None  # our own bus server records: no recording client in this process
    ecu: Child | None = None
    external = False
    errors: list[str] = []
    start = time.monotonic()
    wall: float | None = None
    with tempfile.TemporaryDirectory(prefix="espsim-run-") as tmp:
        work = Path(tmp)
        recorded = work / "bus.log"
        writer = open_log(cfg.log_path)
        try:
            with contextlib.ExitStack() as stack:
                stack.callback(_stop_all, children, cfg.log_path)
                with signals.armed():
                    if bus is None:
                        bus = _start_server(children, work, recorded)
                bus = low_latency(bus)
                recorder = None if in_server else stack.enter_context(recording(bus, trace, writer))
                stack.callback(_stop_all, children, cfg.log_path)  # before the recorder stops
                with signals.armed():
                    plant = Child(
                        "plant",
                        plant_arguments(
                            cfg.scenario_source,
                            cfg.vehicle_source,
                            bus,
                            seed=cfg.seed,
                            duration=cfg.duration,
                            mu=cfg.vehicle.road.mu,
                            esp=cfg.esp,
                            truth=None if streaming else work / "truth.npz",
                            summary=work / "plant.json",
                            auth_key=cfg.auth_key,
                        ),
                        work,
                    )
                    children.append(plant)
                    plant.wait_line("espsim plant ready")
                    external = cfg.esp and (cfg.ecu_command is not None or cfg.ecu == EXTERNAL_ECU)
                    if external:  # the user's ECU (espsim.hil.loop.external)
                        from espsim.hil.loop.external import start_external

                        ecu = start_external(cfg, plant, children, bus, work)
                    elif cfg.esp:  # the plant starts its scenario on the ECU's first request
                        ecu = Child(
                            "ecu",
                            ecu_arguments(
                                cfg.calibration_source,
                                bus,
                                summary=work / "ecu.json",
                                ecu=cfg.ecu_name,
                                fmu=cfg.ecu_fmu,
                                auth_key=cfg.auth_key,
                            ),
                            work,
                            env=plugin_environment(cfg.ecu_name),
                        )
                        children.append(ecu)
                        ecu.wait_line("espsim ecu ready")
                    start = time.monotonic()
                    rss.pids.update((c.name, c.proc.pid) for c in children)
                    with signals.polled() as stop:  # checked between polls, not inside one
                        _supervise(cfg, children, plant, recorder, rss, stop)
                wall = time.monotonic() - start
                if ecu is not None:  # the ECU stops first, while the car is still on the bus
                    code = ecu.stop()
                    if code not in (0, 1) and not external:  # the user's: any exit is fine
                        raise ecu.died()
                time.sleep(0.05)  # the last frames in flight
                if plant.stop() != 0:
                    raise plant.died()
        except RunInterrupted:
            pass  # signals.signum says which
        except LogWriteError as exc:
            errors.append(str(exc))
        finally:
            if in_server and recorded.exists():  # also after a failure: the frames until then
                errors.append(replay(recorded, trace, writer) or "")
            errors.append(close_log(writer) or "")
        if wall is None:  # stopped early: until then
            wall = time.monotonic() - start
        error = next((e for e in errors if e), None)
        if error is not None and not error.startswith(f"{cfg.log_path}:"):
            error = f"{cfg.log_path}: {error}"
        if not (work / "plant.json").exists():  # stopped before the plant was up: no result
            if signals.signum is not None:
                raise RunInterrupted(signals.signum)
            raise LogWriteError(error or "the run stopped before the plant started")
        bus_stats = _final_stats(work / "bus.stderr.txt")
        plant_summary = json.loads((work / "plant.json").read_text())
        ecu_json = work / "ecu.json"
        ecu_summary = json.loads(ecu_json.read_text()) if ecu_json.exists() else None
        truth = None if streaming else TruthTrace.load(work / "truth.npz")
    result = RunResult(
        "realtime",
        trace,
        truth,
        plant_summary,
        ecu_summary,
        wall,
        float(plant_summary.get("simulated_s", 0.0)),
        bus=bus_stats,
        interrupted=signals.name,
        error=error,
        rss_mb=rss.report(),
    )
    result.evaluation = evaluate(cfg, result)
    return result


def _start_server(children: list[Child], work: Path, recorded: Path) -> dict[str, Any]:
    """The run's own bus server, recording its channel to ``recorded``; its bus settings."""
    channel = f"espsim-{os.getpid()}"
    record = ["--record", str(recorded), "--record-channel", channel]
    server = Child("bus", ["bus", "--port", "0", *record], work)
    children.append(server)
    line = server.wait_line("espsim bus listening on ")
    host, port = line.split(" on ", 1)[1].split(",")[0].rsplit(":", 1)
    return {"interface": "socketcand", "channel": channel, "host": host, "port": int(port)}


RSS_EVERY_S = 1.0
"""s between two RSS samples of the run's processes."""


def _supervise(
    cfg: RunConfig,
    children: list[Child],
    plant: Child,
    recorder: Recorder | None,
    rss: RssWatch | None = None,
    stop: Callable[[], None] | None = None,
) -> None:
    """Until the plant says it is done; a child that dies, a plant that does not finish in
    time or a recorder that cannot write the log any more is an error. ``rss`` samples every
    process's RSS at the start, every :data:`RSS_EVERY_S` and at the end."""
    done = plant.line_waiter("espsim plant done")
    deadline = time.monotonic() + cfg.duration + 60.0
    next_sample = time.monotonic()
    if rss is not None:
        rss.sample(first=True)
    while not done.is_set():
        if stop is not None:
            stop()  # a stop signal: RunInterrupted here, never inside poll()
        if rss is not None and time.monotonic() >= next_sample:
            rss.sample()
            next_sample += RSS_EVERY_S
        for child in children:
            if child.proc.poll() is not None:
                raise child.died()
        if recorder is not None and recorder.write_error is not None:
            raise LogWriteError(f"{cfg.log_path}: {recorder.write_error}")
        if time.monotonic() > deadline:
            raise ChildDiedError(
                f"the plant did not finish {cfg.duration:g} s of "
                f"simulation within {cfg.duration + 60:g} s"
            )
        time.sleep(0.005)
    if rss is not None:
        rss.sample(last=True)


def _final_stats(path: Path) -> dict[str, Any] | None:
    """The bus server's last words: ``{"final": stats}`` on its stderr."""
    if not path.exists():
        return None
    for line in reversed(path.read_text(errors="replace").splitlines()):
        if line.startswith('{"final"'):
            stats: dict[str, Any] = json.loads(line)["final"]
            return stats
    return None
