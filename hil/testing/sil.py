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
from pathlib import Path
from typing import Any, Protocol

import can
import numpy as np

from espsim.dbc import Codec
from espsim.dbc.errors import ParameterError
from espsim.dbc.limits import MAX_REALTIME_DURATION_S
from espsim.ecu.calibration import Calibration
from espsim.ecu.diagnostics import DTCS, TEST_FAILED, TEST_FAILED_SINCE_CLEAR, DtcMemory
from espsim.ecu.esp import EspState
from espsim.hil.bus.gateway import Gateway
from espsim.hil.report.trace import Trace
from espsim.hil.testing.faults import FaultInjector
from espsim.plant.driver import DriverInput
from espsim.plant.vehicle import Vehicle

STATES = {s.name.capitalize(): s for s in EspState}
_STATE_NAMES = {int(s): n for n, s in STATES.items()}
DTC_POLL_S = 0.02
"""Process mode: expect_dtc asks the ECU over UDS this often, s."""


class ExpectationError(AssertionError):
    """An expectation that did not hold in time; the message says what was seen."""


@dataclass
class SilConfig:
    """What to run. ``driver`` overrides the scenario's driver inputs; ``ecu`` is the ECU
    algorithm under test (:mod:`espsim.ecu.interface`)."""

    scenario: str = "step-steer"
    vehicle: str | Vehicle = "sedan"
    calibration: str | Calibration | None = None
    esp: bool = True
    seed: int = 0
    mu: float | None = None
    driver: DriverInput | None = None
    mode: str = "lockstep"
    ecu: str | Callable[..., Any] = "espsim"
    """The ECU under test: a name (``pd``, an ``espsim.ecus`` entry point, ``module:Class``)
    or the class itself (in process mode it must be importable as ``module:Class``)."""
    ecu_command: list[str] | None = None
    """Processes mode: your ECU program as the ECU (instead of ``ecu``), e.g.
    ``[sys.executable, "my_ecu.py", "{bus}"]``; ``{bus}`` becomes the ECU side's python-can
    arguments, and ``CAN_INTERFACE``/``CAN_CHANNEL``/``CAN_CONFIG`` name it too
    (:mod:`espsim.hil.loop.external`)."""
    auth_key: str | Path | None = None
    """A SecOC key file: the ECU authenticates its brake and engine requests, the HCU and
    the EMS obey only verified ones (``--auth-key``; :mod:`espsim.dbc.secoc`)."""


class SilRig(Protocol):
    """What :class:`Sil`'s expectations run on: a plant + ECU pair with a recorder on the
    ECU's side, a fault injector between them and a bus for the test."""

    codec: Codec
    trace: Trace
    injector: FaultInjector
    channel: str
    can_bus: can.BusABC | None
    gateway: Gateway | None

    @property
    def now(self) -> float: ...

    def start(self) -> None: ...

    def stop(self) -> None: ...

    def run(self, seconds: float) -> float:
        """Advance by ``seconds`` (s), starting first if need be; returns the new time."""

    def run_until(
        self, condition: Callable[[], bool], within: float, step: float | None = None
    ) -> bool: ...

    def dtc_memory(self) -> DtcMemory | None:
        """The ECU's DTC memory where this process can read it, else None."""

    def read_dtcs(self) -> list[tuple[str, int]] | None:
        """The ECU's DTCs over UDS (0x19 0x02, mask 0xFF) as (J2012 code, status byte), None
        where this rig has no tester (lockstep reads :meth:`dtc_memory`)."""

    def leftovers(self) -> list[str]:
        """What is still running after :meth:`stop` (for the fixture's leak check)."""


class RigParts:
    """What every :class:`SilRig` carries from the start: its configuration, bus channel name,
    codec, fault injector and trace; the test's bus and the gateway once started."""

    def __init__(self, config: SilConfig, channel: str | None = None) -> None:
        from espsim.hil.loop.lockstep import unique_channel

        self.config = config
        self.channel = channel or unique_channel("sil")
        self.codec = Codec()
        self.injector = FaultInjector(self.codec, seed=config.seed)
        self.trace = Trace(self.codec)
        self.can_bus: can.BusABC | None = None
        self.gateway: Gateway | None = None


def make_rig(config: SilConfig, channel: str | None = None) -> SilRig:
    """The rig for ``config.mode``: ``lockstep`` (in this process) or ``processes``."""
    if config.mode == "lockstep":
        from espsim.hil.testing.sil_lockstep import LockstepSilRig

        if config.ecu_command is not None:
            raise ValueError(
                "ecu_command needs mode='processes': your ECU runs in its own process on "
                "the wall clock, lockstep steps everything in this process"
            )

        return LockstepSilRig(config, channel)
    if config.mode == "processes":
        from espsim.hil.testing.sil_processes import ProcessSilRig

        return ProcessSilRig(config, channel)
    raise ValueError(f"sil mode must be lockstep or processes, not {config.mode!r}")


class Sil:
    """Expectations over a running plant + ECU pair (:class:`SilRig`): lockstep by default,
    real processes with ``SilConfig(mode="processes")``."""

    def __init__(
        self, config: SilConfig | None = None, channel: str | None = None, rig: SilRig | None = None
    ) -> None:
        self.config = config or SilConfig()
        self.rig = rig if rig is not None else make_rig(self.config, channel)

    def __getattr__(self, name: str) -> Any:
        """What only one kind of rig has (``plant``, ``ecu``, ``sim`` in lockstep; ``kill``,
        ``children`` with processes) comes from the rig."""
        if name == "rig":  # not set yet: __init__ failed
            raise AttributeError(name)
        return getattr(self.rig, name)

    @property
    def codec(self) -> Codec:
        return self.rig.codec

    @property
    def trace(self) -> Trace:
        """Every frame the ECU's side carried, decoded."""
        return self.rig.trace

    @property
    def injector(self) -> FaultInjector:
        return self.rig.injector

    @property
    def channel(self) -> str:
        """The bus channel name every bus of this SIL starts with."""
        return self.rig.channel

    @property
    def can_bus(self) -> can.BusABC | None:
        """The test's bus on the ECU's side (after :meth:`start`)."""
        return self.rig.can_bus

    @property
    def gateway(self) -> Gateway | None:
        return self.rig.gateway

    # -- lifecycle -----------------------------------------------------------------------
    def start(self) -> Sil:
        self.rig.start()
        return self

    def stop(self) -> None:
        self.rig.stop()

    def leftovers(self) -> list[str]:
        """What is still running after :meth:`stop`."""
        return self.rig.leftovers()

    def __enter__(self) -> Sil:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- time ----------------------------------------------------------------------------
    @property
    def now(self) -> float:
        """Seconds since the start (simulated in lockstep, wall-clock with processes)."""
        return self.rig.now

    def run(self, seconds: float) -> float:
        """Advance by ``seconds`` (starting the rig first if need be); returns the new time.
        ``seconds`` must be finite, >= 0 and at most an hour (a ParameterError otherwise)."""
        check_span("run", "seconds", seconds)
        return self.rig.run(seconds)

    def run_until(
        self, condition: Callable[[], bool], within: float, step: float | None = None
    ) -> bool:
        """Advance until ``condition()`` or ``within`` seconds; True when it held."""
        check_span("run_until", "within", within)
        if step is not None:
            check_span("run_until", "step", step)
        return self.rig.run_until(condition, within, step)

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
        memory = self.rig.dtc_memory()
        start = self.now
        if memory is not None:  # lockstep: the memory itself, every step
            if self.run_until(
                lambda: any(r.definition.code == code for r in memory.active()), within
            ):
                return
            found = [(r.definition.code, r.uds_status) for r in memory.records.values()]
        else:  # processes: over UDS, every DTC_POLL_S
            found = self._uds_dtcs()
            while not any(c == code and s & TEST_FAILED for c, s in found):
                if self.now >= start + within - 1e-9:
                    break
                self.run(DTC_POLL_S)
                found = self._uds_dtcs()
            else:
                return
        text = {d.code: d.text for d in DTCS.values()}
        active = [f"{c} ({text.get(c, '?')})" for c, s in found if s & TEST_FAILED]
        stored = [c for c, s in found if s & TEST_FAILED_SINCE_CLEAR]
        raise ExpectationError(
            f"DTC {code}: expected active within {within:g} s (t={start:.3f} to "
            f"{start + within:.3f} s); active: {', '.join(active) or 'none'}; "
            f"stored since clear: {', '.join(stored) or 'none'}"
        )

    def _uds_dtcs(self) -> list[tuple[str, int]]:
        found = self.rig.read_dtcs()
        if found is None:
            raise NotImplementedError(
                "expect_dtc reads the ECU's DTC memory (lockstep) or asks the ECU over UDS "
                "(processes); an ECU plug-in without a `dtcs` memory has none"
            )
        return found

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


def check_span(method: str, name: str, seconds: float) -> None:
    """A time span given to the SIL: finite, >= 0 s (0: now), at most
    :data:`~dbc.limits.MAX_REALTIME_DURATION_S`."""
    if not (isinstance(seconds, (int, float)) and 0.0 <= seconds <= MAX_REALTIME_DURATION_S):
        raise ParameterError(
            f"Sil.{method}",
            name,
            f"{seconds!r} must be a time in [0, {MAX_REALTIME_DURATION_S:g}] s",
        )
