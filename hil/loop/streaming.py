"""A lockstep run in bounded memory (the ``soak`` kind: :attr:`Maneuver.streaming`).

The frames go to the log as they come and into a
:class:`~espsim.hil.report.stream.StreamTrace` (an envelope, event windows, running error
statistics against the plant's state at each frame); no whole trace and no truth trace are
kept. The plant and the ECU sit on two channels joined by a gateway carrying a
:class:`~espsim.hil.testing.injector.FaultInjector`: the scenario's seeded faults
(:func:`~espsim.hil.scenarios.soak.fault_plan`) are added when they start and dropped when
they end, so the gateway's work does not grow with the run either.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any, cast

from espsim.dbc import Codec
from espsim.hil.loop.interrupt import RunInterrupted, StopSignals
from espsim.hil.loop.rig import LockstepRig
from espsim.hil.report.recorder import close_log, open_log
from espsim.hil.report.stream import StreamTrace

if TYPE_CHECKING:
    from espsim.hil.loop.run import RunConfig, RunResult
    from espsim.hil.testing.faults import Fault

FAULT_LABEL_FIELDS = ("message", "node", "signal", "value", "offset", "gain", "bit")
"""The fields of a fault named in its event label (those it has)."""


def fault_label(fault: Fault) -> str:
    """``"drop SAS_SteeringAngle"``, ``"value IMU_YawRateAccel IMU_YawRate=0"``, ..."""
    words = [fault.kind]
    for name in FAULT_LABEL_FIELDS:
        value = getattr(fault, name, None)
        if value is not None:
            words.append(f"{value:g}" if isinstance(value, float) else str(value))
    return " ".join(words)


def _dtcs(rig: LockstepRig) -> list[dict[str, Any]]:
    """The ECU's stored DTCs now (its summary's)."""
    return list(cast("list[dict[str, Any]]", rig.ecu.summary().get("dtcs", [])))


def run_streaming(cfg: RunConfig, signals: StopSignals | None = None) -> RunResult:
    """Like :func:`~espsim.hil.loop.run.run_lockstep`, for a streaming scenario: the result's
    trace is a :class:`StreamTrace`, its truth None, its evaluation the drift verdict."""
    from espsim.hil.loop.run import RunResult, evaluate
    from espsim.hil.scenarios.soak import fault_plan
    from espsim.hil.testing.injector import FaultInjector

    p = cfg.scenario.params
    signals = signals or StopSignals()
    codec = Codec()
    sims: list[Any] = []

    def truth() -> tuple[float, float, float, float, float]:
        s = sims[0].state
        return math.hypot(s.vx, s.vy), s.r, s.side_slip, s.x, s.y

    trace = StreamTrace(codec, truth, epoch_s=p.epoch_s, settle_s=p.settle_s)
    injector = FaultInjector(codec, seed=cfg.seed)
    plan = fault_plan(p, cfg.duration, cfg.seed)
    events: list[tuple[float, int, Fault | None]] = [(min(p.cycle_s, cfg.duration), 0, None)]
    for planned in plan:
        assert planned.duration_s is not None
        end_s = planned.start_s + planned.duration_s
        events += [(planned.start_s, 1, planned), (end_s, 2, planned)]
    events.append((cfg.duration, 3, None))
    events.sort(key=lambda e: (e[0], e[1]))
    writer = open_log(cfg.log_path, lockstep=True, drop_channel=cfg.bus == "virtual")
    error = None
    wall = 0.0
    try:
        with LockstepRig(
            cfg,
            bus=cfg.bus,
            codec=codec,
            trace=trace,
            writer=writer,
            truth=False,
            gateway_rules=[injector],
            sources=[injector.tick],
        ) as rig:
            sims.append(rig.sim)
            recorder = rig.recorder
            assert recorder is not None
            failed = lambda _: recorder.write_error is not None  # noqa: E731
            scheduled: dict[int, Any] = {}
            start = time.perf_counter()
            try:
                with signals.armed():
                    for at_s, kind, fault in events:
                        if at_s > rig.now:
                            rig.runner.run(at_s - rig.now, until=failed)
                        if recorder.write_error is not None or kind == 3:
                            break
                        if kind == 0:
                            trace.dtcs_start = _dtcs(rig)
                        elif kind == 1 and fault is not None:
                            scheduled[id(fault)] = injector.add(fault)
                            trace.fault_started(rig.now, fault_label(fault))
                        elif fault is not None:
                            injector.discard(scheduled.pop(id(fault)))
                            trace.fault_ended(rig.now, fault_label(fault))
            except RunInterrupted:
                pass  # signals.signum says which
            wall = time.perf_counter() - start
            error = recorder.write_error
            trace.dtcs_end = _dtcs(rig)
            plant, ecu, simulated = rig.plant.summary(), rig.ecu.summary(), rig.sim.t
            cycle_times = rig.ecu.cycle_times
    finally:
        error = close_log(writer) if error is None else error
    result = RunResult(
        "lockstep",
        trace,
        None,
        plant,
        ecu,
        wall,
        simulated,
        interrupted=signals.name,
        error=None if error is None else f"{cfg.log_path}: {error}",
        ecu_cycle_times=cycle_times,
    )
    result.evaluation = evaluate(cfg, result)
    return result
