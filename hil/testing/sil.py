"""A running plant + ECU pair for tests: lockstep (default) or real processes.

The plant and the ECU sit on two channels joined by a :class:`~espsim.hil.bus.gateway.Gateway` that
carries a :class:`~espsim.hil.testing.faults.FaultInjector`.
The test's own bus (``can_bus``) and the recorder
sit on the ECU's side, so what the test sends reaches the ECU directly and what it reads is what
the ECU sees. Expectations (:meth:`Sil.expect_signal`, :meth:`expect_state`, :meth:`expect_dtc`)
advance time until they hold or their deadline passes, then explain themselves.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import can
import numpy as np

from espsim.dbc import Codec
from espsim.ecu.calibration import Calibration, load_calibration
from espsim.ecu.esp import EspState
from espsim.ecu.node import EcuNode
from espsim.hil.bus.gateway import Gateway
from espsim.hil.loop.lockstep import LockstepRunner, open_lockstep_bus, unique_channel
from espsim.hil.loop.run import Recorder
from espsim.hil.report.trace import Trace
from espsim.hil.scenarios.scenario import load_scenario, on_road
from espsim.hil.testing.faults import FaultInjector
from espsim.plant.driver import DriverInput
from espsim.plant.node import PlantNode
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import Vehicle, load_vehicle

STATES = {s.name.capitalize(): s for s in EspState}
_STATE_NAMES = {int(s): n for n, s in STATES.items()}


class ExpectationError(AssertionError):
    """An expectation that did not hold in time; the message says what was seen."""


@dataclass
class SilConfig:
    """What to run. ``driver`` overrides the scenario's driver inputs."""

    scenario: str = "step-steer"
    vehicle: str | Vehicle = "sedan"
    calibration: str | Calibration | None = None
    esp: bool = True
    seed: int = 0
    mu: float | None = None
    driver: DriverInput | None = None
    mode: str = "lockstep"


class Sil:
    """Plant, gateway with faults, ECU, recorder and the test's bus, in lockstep."""

    def __init__(self, config: SilConfig | None = None, channel: str | None = None) -> None:
        self.config = config or SilConfig()
        self.channel = channel or unique_channel("sil")
        self.codec = Codec()
        self.injector = FaultInjector(self.codec, seed=self.config.seed)
        self.trace = Trace(self.codec)
        self._buses: list[can.BusABC] = []
        self._started = False
        self.plant: PlantNode | None = None
        self.ecu: EcuNode | None = None
        self.gateway: Gateway | None = None
        self.can_bus: can.BusABC | None = None
        self._runner: LockstepRunner | None = None

    # -- lifecycle -----------------------------------------------------------------------
    def start(self) -> Sil:
        if self._started:
            return self
        cfg = self.config
        vehicle = cfg.vehicle if isinstance(cfg.vehicle, Vehicle) else load_vehicle(cfg.vehicle)
        scenario, vehicle = on_road(load_scenario(cfg.scenario), vehicle, cfg.mu)
        self.vehicle = vehicle
        self.scenario = scenario
        driver = cfg.driver or scenario.driver(vehicle)
        calibration = (
            cfg.calibration
            if isinstance(cfg.calibration, Calibration)
            else load_calibration(cfg.calibration or vehicle.name)
        )

        def bus(side: str) -> can.BusABC:
            b = open_lockstep_bus(f"{self.channel}-{side}", "virtual")
            self._buses.append(b)
            return b

        plant_bus, gw_a, gw_b, ecu_bus, probe, test_bus = (
            bus("plant"),
            bus("plant"),
            bus("ecu"),
            bus("ecu"),
            bus("ecu"),
            bus("ecu"),
        )
        self.sim = PlantSimulation(vehicle, driver)
        self.plant = PlantNode(plant_bus, self.codec, self.sim, seed=cfg.seed)
        self.ecu = EcuNode(ecu_bus, self.codec, calibration, enabled=cfg.esp)
        self.gateway = Gateway(gw_a, gw_b, [self.injector], [self.injector])
        self.gateway.sources_b.append(self.injector.tick)
        self.recorder = Recorder(probe, self.trace)
        self.can_bus = test_bus
        self._runner = LockstepRunner(
            [self.plant, self.gateway, self.ecu, self.gateway, self.recorder]
        )
        self._started = True
        return self

    def stop(self) -> None:
        for b in self._buses:
            b.shutdown()
        self._buses.clear()
        self._started = False

    def __enter__(self) -> Sil:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- time ----------------------------------------------------------------------------
    @property
    def now(self) -> float:
        """Simulated seconds since the start."""
        return self._runner.clock.now() if self._runner else 0.0

    def run(self, seconds: float) -> float:
        """Advance by ``seconds``; returns the new time."""
        self.start()
        assert self._runner is not None
        return self._runner.run(seconds)

    def run_until(self, condition: Callable[[], bool], within: float, step: float = 0.001) -> bool:
        """Advance until ``condition()`` or ``within`` seconds; True when it held."""
        self.start()
        deadline = self.now + within
        while True:
            if condition():
                return True
            if self.now >= deadline - 1e-9:
                return False
            self.run(step)

    # -- recorded signals ----------------------------------------------------------------
    def signal(self, message: str, signal: str) -> tuple[np.ndarray, np.ndarray]:
        """(times, values) of a signal as the ECU's side of the bus carried it."""
        return self.trace.signal(message, signal)

    def last(self, message: str, signal: str) -> tuple[float, float] | None:
        """(time, value) of the latest ``message.signal`` the ECU's side carried, or None."""
        return self.trace.last(message, signal)

    # -- expectations --------------------------------------------------------------------
    def expect_signal(
        self,
        message: str,
        signal: str,
        expected: float | Callable[[float], bool],
        tolerance: float = 0.0,
        within: float = 1.0,
    ) -> float:
        """Wait until the latest ``message.signal`` satisfies ``expected`` (a value, ± the
        tolerance, or a predicate); returns it. A value older than the message's timeout does
        not count. Raises :class:`ExpectationError` explaining what was seen otherwise."""
        __tracebackhide__ = True  # a failure shows the test's line, not these
        self.codec.network.message(message).cantools_message.get_signal_by_name(signal)
        if callable(expected):
            check = expected
            wanted = f"a value for which {getattr(expected, '__name__', 'the predicate')} holds"
        else:
            target = float(expected)

            def check(v: float) -> bool:
                return abs(v - target) <= tolerance + 1e-9

            wanted = f"{target:g}" + (f" ± {tolerance:g}" if tolerance else "")
        return self._wait_for(message, signal, check, wanted, within)

    def expect_state(self, state: str, within: float = 1.0) -> None:
        """Wait until ``ESP_Status.ESP_State`` is ``state`` (Init, Ready, Intervening,
        Degraded, Fault, Off)."""
        __tracebackhide__ = True
        if state not in STATES:
            raise ValueError(f"unknown ESP state {state!r}; states: {', '.join(STATES)}")
        value = int(STATES[state])
        self._wait_for(
            "ESP_Status",
            "ESP_State",
            lambda v: int(v) == value,
            f"{state} ({value})",
            within,
            _STATE_NAMES,
        )

    def _stale_after(self, message: str) -> float:
        """s: a value older than this (the message's timeout) no longer counts."""
        return self.codec.network.message(message).default_timeout_s or 1.0

    def _wait_for(
        self,
        message: str,
        signal: str,
        check: Callable[[float], bool],
        wanted: str,
        within: float,
        names: dict[int, str] | None = None,
    ) -> float:
        __tracebackhide__ = True
        start = self.now
        stale_after = self._stale_after(message)

        def holds() -> bool:  # the latest value, if it is not older than the message timeout
            last = self.last(message, signal)
            return (
                last is not None
                and self.now - last[0] <= stale_after + 1e-9
                and bool(check(last[1]))
            )

        if self.run_until(holds, within):
            last = self.last(message, signal)
            assert last is not None
            return last[1]
        raise ExpectationError(self._explain(message, signal, wanted, start, within, names))

    def expect_dtc(self, code: str, within: float = 1.0) -> None:
        """Wait until the ECU has DTC ``code`` (e.g. U0126) active (test failed)."""
        __tracebackhide__ = True
        self.start()
        assert self.ecu is not None
        memory = self.ecu.esp.dtcs
        start = self.now
        if self.run_until(lambda: any(r.definition.code == code for r in memory.active()), within):
            return
        active = [f"{r.definition.code} ({r.definition.text})" for r in memory.active()]
        stored = [r.definition.code for r in memory.stored()]
        raise ExpectationError(
            f"DTC {code}: expected active within {within:g} s (t={start:.3f} to "
            f"{start + within:.3f} s); active: {', '.join(active) or 'none'}; "
            f"stored since clear: {', '.join(stored) or 'none'}"
        )

    def _explain(
        self,
        message: str,
        signal: str,
        wanted: str,
        start: float,
        within: float,
        names: dict[int, str] | None = None,
    ) -> str:
        def show(x: float) -> str:
            return f"{names[int(x)]} ({int(x)})" if names and int(x) in names else f"{x:g}"

        t, v = self.signal(message, signal)
        window = (t >= start - 1e-9) & (t <= start + within + 1e-9)
        seen = v[window]
        text = (
            f"{message}.{signal}: expected {wanted} within {within:g} s "
            f"(t={start:.3f} to {start + within:.3f} s); "
        )
        if not t.size:
            return text + "no frame of the message was accepted at all"
        text += f"last seen {show(v[-1])} at t={t[-1]:.3f} s"
        stale_after = self._stale_after(message)
        if self.now - t[-1] > stale_after:
            text += f" (older than the {stale_after * 1000:g} ms timeout: stale)"
        if seen.size:
            text += (
                f"; {seen.size} frames in the window, from {show(seen.min())} to {show(seen.max())}"
            )
        else:
            text += "; no frame in the window"
        return text
