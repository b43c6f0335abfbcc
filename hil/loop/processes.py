"""``espsim run`` with separate OS processes: bus server, ECU, plant, supervised.

Start order: the bus server (unless a bus was given), the ECU, then the plant (whose clock
starts the scenario). This process records the bus. When the plant has finished, the ECU and
the server are stopped with SIGTERM and write their results. A child that dies early stops the
run: everything else is terminated and :class:`ChildDiedError` names the child, its exit code and
the end of its error output. Children die with this process (Linux ``PR_SET_PDEATHSIG``), so
even a killed supervisor leaves no orphans.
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
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import can

from espsim.dbc import Codec
from espsim.dbc.errors import EspsimError
from espsim.hil.bus.opening import low_latency
from espsim.hil.fmi import EcuFmu
from espsim.hil.loop.environment import plugin_environment
from espsim.hil.loop.rig import DEFAULT_ECU, EXTERNAL_ECU
from espsim.hil.loop.run import RunConfig, RunResult
from espsim.hil.report.recorder import Recorder, open_log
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
            start_new_session=argv is not None,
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


def plant_arguments(
    scenario: str,
    vehicle: str,
    bus: dict[str, Any],
    *,
    seed: int,
    duration: float,
    mu: float | None,
    esp: bool,
    truth: Path | None = None,
    summary: Path | None = None,
    auth_key: Path | None = None,
) -> list[str]:
    """``espsim plant`` arguments of a run's plant process: it holds the car at the end; with
    an ECU it starts on its first brake request (``auth_key``: authenticator, so whole pairs)."""
    return [
        "plant",
        "--scenario",
        scenario,
        "--vehicle",
        vehicle,
        *(["--mu", repr(mu)] if mu is not None else []),
        "--seed",
        str(seed),
        "--duration",
        repr(duration),
        *(["--truth", str(truth)] if truth is not None else []),
        *(["--summary", str(summary)] if summary is not None else []),
        "--hold",
        *(["--start-on", "ESP_BrakeRequest" + ("Auth" if auth_key else "")] if esp else []),
        *(["--auth-key", str(auth_key.resolve())] if auth_key is not None else []),
        *bus_arguments(bus),
    ]


def ecu_arguments(
    calibration: str,
    bus: dict[str, Any],
    *,
    off: bool = False,
    summary: Path | None = None,
    ecu: str = DEFAULT_ECU,
    fmu: EcuFmu | None = None,
    auth_key: Path | None = None,
) -> list[str]:
    """``espsim ecu`` arguments of a run's ECU process."""
    return [
        "ecu",
        "--calibration",
        calibration,
        *(["--ecu", ecu] if ecu != DEFAULT_ECU else []),
        *(
            ["--ecu-fmu", str(fmu.fmu.resolve()), "--fmu-map", str(fmu.map.resolve())]
            if fmu is not None
            else []
        ),
        *(["--off"] if off else []),
        *(["--summary", str(summary)] if summary is not None else []),
        *(["--auth-key", str(auth_key.resolve())] if auth_key is not None else []),
        *bus_arguments(bus),
    ]


def bus_arguments(config: dict[str, Any]) -> list[str]:
    """python-can settings as the ``-i/-c/-b/--bus-kwargs`` arguments of a child."""
    args: list[str] = []
    rest = dict(config)
    if "interface" in rest:
        args += ["-i", str(rest.pop("interface"))]
    if "channel" in rest:
        args += ["-c", str(rest.pop("channel"))]
    if "bitrate" in rest:
        args += ["-b", str(rest.pop("bitrate"))]
    if rest.pop("fd", False):
        args.append("--fd")
    if "data_bitrate" in rest:
        args += ["--data-bitrate", str(rest.pop("data_bitrate"))]
    if rest:
        args += ["--bus-kwargs", *(f"{k}={v}" for k, v in rest.items())]
    return args


@contextlib.contextmanager
def _recording(
    config: dict[str, Any], trace: Trace, writer: can.Listener | None
) -> Iterator[threading.Event]:
    bus = can.Bus(**config)
    recorder = Recorder(bus, trace, writer)
    stop = threading.Event()
    thread = threading.Thread(
        target=recorder.record_until, args=(stop,), name="espsim-recorder", daemon=True
    )
    thread.start()
    try:
        yield stop
    finally:
        stop.set()
        thread.join(timeout=2.0)
        bus.shutdown()


def _replay(path: Path, trace: Trace, writer: can.Listener | None) -> None:
    """The bus server's recording (candump log) into the trace and the user's log."""
    for msg in can.LogReader(str(path)):
        trace.on_frame(msg, msg.timestamp)
        if writer is not None:
            writer.on_message_received(msg)


def run_processes(cfg: RunConfig, bus: dict[str, Any] | None) -> RunResult:
    """Bus server (unless ``bus`` is given), ECU and plant as processes, in real time."""
    codec = Codec()
    trace = Trace(codec)
    children: list[Child] = []
    in_server = bus is None  # our own bus server records: no recording client in this process
    with tempfile.TemporaryDirectory(prefix="espsim-run-") as tmp:
        work = Path(tmp)
        recorded = work / "bus.log"
        writer = open_log(cfg.log_path)
        try:
            if bus is None:
                channel = f"espsim-{os.getpid()}"
                record = ["--record", str(recorded), "--record-channel", channel]
                server = Child("bus", ["bus", "--port", "0", *record], work)
                children.append(server)
                line = server.wait_line("espsim bus listening on ")
                host, port = line.split(" on ", 1)[1].split(",")[0].rsplit(":", 1)
                bus = {
                    "interface": "socketcand",
                    "channel": channel,
                    "host": host,
                    "port": int(port),
                }
            bus = low_latency(bus)
            recording = contextlib.nullcontext() if in_server else _recording(bus, trace, writer)
            with recording:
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
                        truth=work / "truth.npz",
                        summary=work / "plant.json",
                        auth_key=cfg.auth_key,
                    ),
                    work,
                )
                children.append(plant)
                plant.wait_line("espsim plant ready")
                ecu: Child | None = None
                external = cfg.esp and (cfg.ecu_command is not None or cfg.ecu == EXTERNAL_ECU)
                if external:  # the user's ECU (espsim.hil.loop.external)
                    from espsim.hil.loop.external import start_external

                    ecu = start_external(cfg, plant, children, bus, work)
                elif cfg.esp:  # the plant starts its scenario on the ECU's first brake request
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
                done = plant.line_waiter("espsim plant done")
                deadline = start + cfg.duration + 60.0
                while not done.is_set():
                    for child in children:
                        if child.proc.poll() is not None:
                            raise child.died()
                    if time.monotonic() > deadline:
                        raise ChildDiedError(
                            f"the plant did not finish {cfg.duration:g} s of "
                            f"simulation within {cfg.duration + 60:g} s"
                        )
                    time.sleep(0.005)
                wall = time.monotonic() - start
                if ecu is not None:  # the ECU stops first, while the car is still on the bus
                    code = ecu.stop()
                    if code not in (0, 1) and not external:  # the user's: any exit is fine
                        raise ecu.died()
                time.sleep(0.05)  # the last frames in flight
                if plant.stop() != 0:
                    raise plant.died()
        finally:
            for child in reversed(children):
                child.stop()
                child.keep_stderr(cfg.log_path)
            if in_server and recorded.exists():  # also after a failure: the frames until then
                _replay(recorded, trace, writer)
            if writer is not None:
                writer.stop()
        bus_stats = _final_stats(work / "bus.stderr.txt")
        plant_summary = json.loads((work / "plant.json").read_text())
        ecu_summary = json.loads((work / "ecu.json").read_text()) if ecu and not external else None
        truth = TruthTrace.load(work / "truth.npz")
    result = RunResult(
        "realtime",
        trace,
        truth,
        plant_summary,
        ecu_summary,
        wall,
        float(plant_summary.get("simulated_s", 0.0)),
        bus=bus_stats,
    )
    result.evaluation = cfg.scenario.evaluate(trace, truth, cfg.vehicle)
    return result


def _final_stats(path: Path) -> dict[str, Any] | None:
    """The bus server's last words: ``{"final": stats}`` on its stderr."""
    if not path.exists():
        return None
    for line in reversed(path.read_text(errors="replace").splitlines()):
        if line.startswith('{"final"'):
            stats: dict[str, Any] = json.loads(line)["final"]
            return stats
    return None
