"""An FMU (FMI 2.0 or 3.0 co-simulation) as the ESP ECU on the bus: frames in and out through
espsim's codec, the FMU stepped every 10 ms cycle.

Each cycle (the schedule of :class:`espsim.ecu.task.PeriodicTask`, as espsim's ECU: on the
grid, or on the ``sync_on`` message): apply timeouts, set the FMU's inputs from the decoded
signals (E2E and timeout checks by the codec's receiver), make one 10 ms communication step,
read its outputs
and send ``ESP_BrakeRequest`` and ``ESP_EngineRequest`` (every cycle), ``ESP_Status`` (every
2nd) and ``ESP_Monitor`` (every 10th), with espsim's counters and CRCs, values saturated at the
DBC range. The FMU's time is the number of cycles times 10 ms from the first cycle (the SIL
clock in lockstep). An FMU that fails (an error status, a non-finite output, an FMI 3.0 step
that asks to terminate) puts the node in Fault for the rest of the run: zero requests, state
Fault, warning lamp on.
"""

from __future__ import annotations

import logging
import math
import time

import can

from espsim.dbc import Codec
from espsim.ecu.esp import EspState
from espsim.ecu.task import PERIOD_S, PeriodicTask
from espsim.hil.fmi import EcuFmu
from espsim.hil.fmi.fmu import Fmu, open_fmu, read_description
from espsim.hil.fmi.fmu_map import FmuMap, load_map

log = logging.getLogger(__name__)

"""As :mod:`espsim.ecu.node`: a sync frame starts a cycle only this many periods after the
last one; without one, the next cycle runs this many periods later."""
MESSAGES = ("ESP_BrakeRequest", "ESP_EngineRequest", "ESP_Status", "ESP_Monitor")
EVERY = {"ESP_BrakeRequest": 1, "ESP_EngineRequest": 1, "ESP_Status": 2, "ESP_Monitor": 10}
"""Cycles between two frames of each ECU message."""
_MONITOR = "ESP_Monitor"


class FmuEcuNode(PeriodicTask):
    """The FMU ECU on ``bus``; ``poll(now)`` is called by a clock-driven loop (≥ 100 Hz)."""

    esp = None
    """No espsim algorithm (the SIL fixture looks for its DTC memory)."""

    def __init__(
        self,
        bus: can.BusABC,
        codec: Codec,
        fmu_map: FmuMap,
        fmu: Fmu,
        *,
        enabled: bool = True,
        sync_on: str | None = None,
        period_s: float = PERIOD_S,
    ) -> None:
        super().__init__(bus, codec, period_s, sync_on, "FMU ECU")
        self.map = fmu_map
        self.fmu = fmu
        self.enabled = enabled
        self.on_cycle = None
        self._initialized = False
        net = codec.network
        self._specs = {name: net.message(name) for name in MESSAGES}
        self._base = {name: self._defaults(name) for name in MESSAGES}
        self._last_input = [e.default or 0.0 for e in fmu_map.inputs]
        self._in_refs: dict[str, list[int]] = {}
        for entry in fmu_map.inputs:
            self._in_refs.setdefault(entry.variable.type, []).append(entry.variable.reference)
        self._out_refs: dict[str, list[int]] = {}
        self._out_index: list[tuple[str, int]] = []
        for out in fmu_map.outputs:
            refs = self._out_refs.setdefault(out.variable.type, [])
            self._out_index.append((out.variable.type, len(refs)))
            refs.append(out.variable.reference)
        self._monitor_own = {
            s.name
            for s in self._specs[_MONITOR].signals
            if (_MONITOR, s.name) not in fmu_map.defaults
            and all(o.signal != s.name for o in fmu_map.outputs)
        }

    def _defaults(self, name: str) -> dict[str, float]:
        spec = self._specs[name]
        given = self.map.defaults
        return {
            s.name: given.get((name, s.name), min(max(0.0, s.minimum), s.maximum))
            for s in spec.signals
        }

    def run_cycle(self, now: float) -> None:
        start = time.perf_counter()
        self.rx.update(now)
        values: dict[str, dict[str, float]] | None = None
        if self.fault is None and self.enabled:
            try:
                values = self._step(now)
            except Exception as exc:  # the FMU's failure is the ECU's: safe state, not a crash
                log.exception("FMU ECU cycle failed at t=%.3f s: entering Fault", now)
                self.fault = f"{type(exc).__name__}: {exc}"
        if values is None:
            values = self._safe_state(EspState.FAULT if self.fault else EspState.OFF)
        self._send_all(now, values)
        self.cycle_done(now, time.perf_counter() - start)

    def _step(self, now: float) -> dict[str, dict[str, float]]:
        fmu = self.fmu
        if not self._initialized:
            fmu.initialize(now, self.map.parameters)
            self._initialized = True
        by_type: dict[str, tuple[list[int], list[float]]] = {
            kind: (refs, []) for kind, refs in self._in_refs.items()
        }
        rx = self.rx
        for i, entry in enumerate(self.map.inputs):
            state = rx[entry.message]
            if entry.signal is None:
                value = 1.0 if state.usable else 0.0
            elif state.usable:
                value = entry.scaling(state.values[entry.signal])
                self._last_input[i] = value
            elif entry.default is not None:
                value = entry.default
            else:
                value = self._last_input[i]
            by_type[entry.variable.type][1].append(value)
        fmu.set(by_type)
        fmu.step(self.period_s)
        got = fmu.get(self._out_refs)
        values = {name: dict(base) for name, base in self._base.items()}
        for out, (kind, index) in zip(self.map.outputs, self._out_index, strict=True):
            value = out.scaling(got[kind][index])
            if not math.isfinite(value):
                raise ValueError(
                    f"FMU output {out.variable.name!r} for {out.message}.{out.signal} is {value}"
                )
            values[out.message][out.signal] = value
        return values

    def _safe_state(self, state: EspState) -> dict[str, dict[str, float]]:
        values = {name: {s.name: 0.0 for s in spec.signals} for name, spec in self._specs.items()}
        values["ESP_Status"]["ESP_State"] = float(int(state))
        values["ESP_Status"]["ESP_WarningLamp"] = 1.0 if state == EspState.FAULT else 0.0
        return values

    # -- frames out ----------------------------------------------------------------------------
    def _send_all(self, now: float, values: dict[str, dict[str, float]]) -> None:
        for name in MESSAGES:
            if self.cycles % EVERY[name]:
                continue
            frame = values[name]
            if name == _MONITOR:
                self._monitor(frame)
            self.send(self._specs[name], now, frame)  # saturated at the DBC range

    def _monitor(self, frame: dict[str, float]) -> None:
        own = self.monitor_values()
        for name in self._monitor_own:
            frame[name] = float(own.get(name, frame[name]))

    # -- reporting -----------------------------------------------------------------------------
    def summary(self) -> dict[str, object]:
        """The keys of :meth:`espsim.ecu.node.EcuNode.summary`, and the FMU's."""
        desc = self.fmu.description
        return {
            **self.timing_summary(),
            "sent": dict(self.sent),
            "send_errors": self.send_errors,
            "received": self.rx.summary(),
            "dtcs": [],
            "fault": self.fault,
            "fmu": {
                "file": str(desc.path),
                "model": desc.model_name,
                "fmi_version": desc.fmi_version,
                "map": str(self.map.path),
                "steps": self.fmu.steps,
            },
        }

    def close(self) -> None:
        """Free the FMU instance and its unpacked files."""
        self.fmu.close()


def build_fmu_ecu(
    spec: EcuFmu,
    bus: can.BusABC,
    codec: Codec,
    *,
    esp: bool = True,
    sync_on: str | None = None,
) -> FmuEcuNode:
    """The FMU ECU node on ``bus``: the FMU and map of ``spec``, checked, instantiated."""
    description = read_description(spec.fmu)
    fmu_map = load_map(spec.map, description, codec.network)
    return FmuEcuNode(bus, codec, fmu_map, open_fmu(description), enabled=esp, sync_on=sync_on)
