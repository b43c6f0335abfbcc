"""The SIL with real processes: plant and ECU as children on the bus server, in real time.

A :class:`~espsim.hil.testing.sil.SilRig` for :class:`~espsim.hil.testing.sil.Sil`: the plant
and the ECU on two channels of a bus server (run in a thread of this process), a gateway with
the fault injector between them (a thread, 1 ms), the recorder and the test's bus on the ECU's
channel. Time is wall-clock seconds since both processes were ready (frames and faults before
that are at time 0). Processes can be killed and restarted (:meth:`ProcessSilRig.kill`).
"""

from __future__ import annotations

import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can

from espsim.ecu.diagnostics import DtcMemory
from espsim.ecu.plugins import reference as plugin_reference
from espsim.hil.bus.gateway import Gateway
from espsim.hil.bus.opening import low_latency
from espsim.hil.bus.server import BusServer
from espsim.hil.loop.environment import plugin_environment
from espsim.hil.loop.external import DEFAULT_WAIT_S, ExternalEcu, wait_for_ecu
from espsim.hil.loop.processes import Child, ecu_arguments, plant_arguments
from espsim.hil.loop.rig import default_calibration
from espsim.hil.report.recorder import Recorder
from espsim.hil.testing.sil import RigParts, SilConfig
from espsim.plant.vehicle import load_vehicle

TICK_S = 0.001


class ProcessSilRig(RigParts):
    """The plant and the ECU as separate OS processes on an in-thread bus server."""

    def __init__(self, config: SilConfig, channel: str | None = None) -> None:
        super().__init__(config, channel)
        self._buses: list[can.BusABC] = []
        self._started = False
        self.children: dict[str, Child] = {}
        self._args: dict[str, list[str]] = {}
        self._server: BusServer | None = None
        self._threads: list[threading.Thread] = []
        self._stop = threading.Event()
        self._t0 = 0.0
        self._lock = threading.Lock()
        self._kills: list[tuple[str, float, float | None]] = []
        self._dead: dict[str, bool] = {}
        self._ecu_env: dict[str, str] | None = None
        """The ECU process's environment (a plug-in's module path), None: inherited."""
        self._ecu_bus: dict[str, Any] = {}
        """The ECU side's python-can settings (for ``ecu_command``)."""
        self._work = tempfile.TemporaryDirectory(prefix="espsim-sil-")
        self._tester: Any = None
        """udsoncan's client for read_dtcs, opened on first use."""

    # -- lifecycle -----------------------------------------------------------------------
    def start(self) -> None:
        if self._started:
            return
        cfg = self.config
        if (
            not isinstance(cfg.vehicle, str)
            or not (cfg.calibration is None or isinstance(cfg.calibration, str))
            or cfg.driver is not None
        ):
            raise ValueError(
                "process mode takes vehicle, calibration and scenario by name or "
                "file (the processes load them), not as objects or a driver"
            )
        vehicle: str = cfg.vehicle
        calibration: str = cfg.calibration or default_calibration(load_vehicle(vehicle), vehicle)
        self._server = BusServer(port=0).start()
        host, port = self._server.host, self._server.port

        def config(side: str) -> dict[str, Any]:
            return low_latency(
                {
                    "interface": "socketcand",
                    "channel": f"{self.channel}-{side}",
                    "host": host,
                    "port": port,
                }
            )

        def bus(side: str) -> can.BusABC:
            b = can.Bus(**config(side))
            self._buses.append(b)
            return b

        gw_a, gw_b, probe, test_bus = bus("plant"), bus("ecu"), bus("ecu"), bus("ecu")
        self.gateway = Gateway(gw_a, gw_b, [self.injector], [self.injector])
        self.gateway.sources_b.append(self.injector.tick)
        self.recorder = Recorder(probe, self.trace)
        self.can_bus = test_bus
        work = Path(self._work.name)
        scenario = cfg.scenario
        auth_key = None if cfg.auth_key is None else Path(cfg.auth_key)
        self._args["plant"] = plant_arguments(
            scenario,
            cfg.vehicle,
            config("plant"),
            seed=cfg.seed,
            duration=3600.0,
            mu=cfg.mu,
            esp=cfg.esp,
            auth_key=auth_key,
        )
        ecu = cfg.ecu if isinstance(cfg.ecu, str) else plugin_reference(cfg.ecu)
        self._ecu_env = plugin_environment(ecu)
        self._args["ecu"] = ecu_arguments(
            calibration, config("ecu"), off=not cfg.esp, ecu=ecu, auth_key=auth_key
        )
        self._ecu_bus = config("ecu")
        self._spawn_threads()  # until the processes are ready, ``now`` stays 0
        self.children["plant"] = Child("plant", self._args["plant"], work)
        self.children["plant"].wait_line("espsim plant ready")
        self.children["ecu"] = self._spawn("ecu")
        if cfg.ecu_command is None:
            self.children["ecu"].wait_line("espsim ecu ready")
        elif cfg.esp:  # the user's ECU says nothing: ready when the plant has its 1st request
            what = self.children["ecu"].label
            user_ecu = [self.children["ecu"]]
            wait_for_ecu(self.children["plant"], user_ecu, DEFAULT_WAIT_S, what, hint="")
        self._t0 = time.monotonic()  # the one time origin: frames before it are at 0
        self._started = True

    def _spawn(self, name: str) -> Child:
        """Start the ``plant`` or ``ecu`` process (the user's ``ecu_command`` if given)."""
        work = Path(self._work.name)
        if name == "ecu" and self.config.ecu_command is not None:
            return ExternalEcu(self.config.ecu_command, self._ecu_bus, work)
        env = self._ecu_env if name == "ecu" else None
        return Child(name, self._args[name], work, env=env)

    def _spawn_threads(self) -> None:
        def gateway_loop() -> None:
            assert self.gateway is not None
            next_tick = time.monotonic()
            while not self._stop.is_set():
                now = self.now
                with self._lock:
                    self.gateway.poll(now)
                    restarts = self._apply_kills(now)
                for name in restarts:  # spawning takes ~10 ms: not while frames wait
                    child = self._spawn(name)
                    with self._lock:
                        self.children[name] = child
                        self._dead[name] = False
                next_tick += TICK_S
                delay = next_tick - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                else:
                    next_tick = time.monotonic()

        def recorder_loop() -> None:  # frames timed like the faults: seconds since the start
            self.recorder.record_until(self._stop, self._lock, lambda: self.now)

        for target, name in (
            (gateway_loop, "espsim-sil-gateway"),
            (recorder_loop, "espsim-sil-recorder"),
        ):
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)

    def stop(self) -> None:
        if self._tester is not None:
            self._tester.close()
            self._tester = None
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=2.0)
        self._threads.clear()
        for child in self.children.values():
            child.stop()
        self.children.clear()
        for b in self._buses:
            b.shutdown()
        self._buses.clear()
        if self._server is not None:
            self._server.stop()
            self._server = None
        self._work.cleanup()
        self._started = False

    # -- time ----------------------------------------------------------------------------
    @property
    def now(self) -> float:
        return time.monotonic() - self._t0 if self._t0 else 0.0

    def run(self, seconds: float) -> float:
        self.start()
        end = self.now + seconds
        while self.now < end:
            self._check_children()
            time.sleep(min(0.01, max(0.0, end - self.now)))
        return self.now

    def run_until(
        self, condition: Callable[[], bool], within: float, step: float | None = None
    ) -> bool:
        self.start()
        step = 0.005 if step is None else step
        deadline = self.now + within
        while True:
            with self._lock:
                held = condition()
            if held:
                return True
            if self.now >= deadline:
                return False
            self._check_children()
            time.sleep(step)

    def _check_children(self) -> None:
        for name, child in self.children.items():
            if child.proc.poll() is not None and not self._dead.get(name):
                raise child.died()

    # -- faults on processes -------------------------------------------------------------
    def kill(self, process: str, start: float, duration: float | None = None) -> None:
        """SIGKILL ``plant`` or ``ecu`` at ``start`` s; start it again after ``duration``."""
        if process not in ("plant", "ecu"):
            raise ValueError(f"can kill 'plant' or 'ecu', not {process!r}")
        self._kills.append((process, start, duration))

    def _apply_kills(self, now: float) -> list[str]:
        """Kill what is due; returns the killed processes due to be started again."""
        restarts = []
        for i, (name, start, duration) in enumerate(self._kills):
            child = self.children.get(name)
            if child is None or start < 0:  # start < 0: this kill is over
                continue
            if now >= start and not self._dead.get(name):
                self._dead[name] = True  # first: a supervisor check in between must not fail
                child.proc.kill()
            restart_at = None if duration is None else start + duration
            if restart_at is not None and now >= restart_at and self._dead.get(name):
                child.stop()
                restarts.append(name)
                self._kills[i] = (name, -1.0, None)
        return restarts

    def dtc_memory(self) -> DtcMemory | None:
        return None  # in the ECU process: read_dtcs asks it over UDS

    def read_dtcs(self) -> list[tuple[str, int]] | None:
        """The ECU's DTCs over UDS (udsoncan's client on a bus of the ECU's side); None when
        the ECU does not answer (a user's ECU program without UDS)."""
        from udsoncan.exceptions import TimeoutException

        from espsim.hil.testing.uds_client import dtc_code, sleeping_step, stepped_client

        self.start()
        if self._tester is None:
            bus = can.Bus(**self._ecu_bus)
            self._buses.append(bus)
            self._tester = stepped_client(
                bus, self.codec.network, sleeping_step(), time.monotonic, p2_s=1.0
            )
            self._tester.open()
        try:
            dtcs = self._tester.get_dtc_by_status_mask(0xFF).service_data.dtcs
        except TimeoutException:
            return None
        return [(dtc_code(d.id), d.status.get_byte_as_int()) for d in dtcs]

    def leftovers(self) -> list[str]:
        return ["the bus server (still running)"] if self._server is not None else []
