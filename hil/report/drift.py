"""The verdict of a soak run on drift, from a :class:`~espsim.hil.report.stream.StreamTrace`.

The metrics (``espsim run --json`` → ``metrics``; "clean" samples: no fault active nor within
``settle_s`` after one, the ESP past Init and not degraded):

- ``cycles``, ``faults_injected``, ``events`` (windows opened: interventions, active-DTC
  changes, fault starts and ends), ``epochs`` (of ``epoch_s``);
- per estimator error (``speed_error`` m/s: ESP_VehicleSpeed − true speed; ``yaw_rate_error``
  deg/s: IMU_YawRate − true yaw rate; ``side_slip_error`` deg: ESP_SideSlipAngle − true side
  slip while the car is faster than 5 m/s, as the scenarios' metrics; lockstep only, the
  plant's truth): ``<error>_rms_first``, ``<error>_rms_last`` (the first and last epochs
  with clean samples), ``<error>_max`` (clean) and
  ``<error>_drift`` (last RMS / first RMS);
- ``frames_lost_clean``, ``frames_rejected_clean`` (counter gaps and E2E rejections outside
  faults), ``frames_lost_in_faults``, ``frames_rejected_in_faults``, ``counter_wraps_min``
  (the fewest times a 4-bit alive counter went round, over the E2E messages);
- ``dtcs_start``, ``dtcs_end`` (the ECU's stored DTC codes at the end of the first driving
  cycle, before any fault, and at the end; lockstep), ``dtcs_active_end`` (test failed at
  the end), ``dtcs_unexplained`` (stored codes that failed first or last outside every fault
  and its settling time), and
  ``active_dtcs_end`` (ESP_ActiveDTCs on the bus at the end), ``esp_state_end``.

The verdict passes when the clean errors stay within their bounds, no error's RMS drifts by
more than ``max_drift`` (+ 0.05 of its unit), no frame is lost or rejected outside faults,
every alive counter wrapped, no DTC is active at the end or unexplained, the memory was empty
at the start and the ESP ended Ready or intervening (README "Long runs and soak").
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from espsim.dbc.e2e import COUNTER_MODULO
from espsim.ecu.esp import EspState
from espsim.hil.report.stream import ERRORS

if TYPE_CHECKING:
    from espsim.hil.report.stream import StreamTrace
    from espsim.hil.scenarios.soak import SoakParams

DRIFT_FLOOR = 0.05
"""An RMS error may grow by this (its own unit) whatever the ratio (noise on tiny errors)."""


def drift_verdict(trace: StreamTrace, p: SoakParams) -> dict[str, Any]:
    """The soak metrics and verdict (see the module)."""
    trace.flush()
    out: dict[str, Any] = {
        "cycles": int((trace.last_s - trace.start) // p.cycle_s),
        "faults_injected": len(trace.faults),
        "events": trace.windows.events,
        "epochs": len(trace.epochs),
    }
    ok = True
    bounds = (p.max_speed_error_mps, p.max_yaw_rate_error_deg_s, p.max_side_slip_error_deg)
    names = ("speed_error", "yaw_rate_error", "side_slip_error")
    assert len(names) == len(ERRORS)
    epochs = [trace.epochs[k] for k in sorted(trace.epochs)]
    for k, (name, bound) in enumerate(zip(names, bounds, strict=True)):
        used = [e for e in epochs if e[k, 0] > 0]
        if not used:
            out |= {f"{name}_rms_first": None, f"{name}_rms_last": None, f"{name}_max": None}
            out[f"{name}_drift"] = None
            continue
        first = float(np.sqrt(used[0][k, 1] / used[0][k, 0]))
        last = float(np.sqrt(used[-1][k, 1] / used[-1][k, 0]))
        largest = float(max(e[k, 2] for e in used))
        out[f"{name}_rms_first"], out[f"{name}_rms_last"], out[f"{name}_max"] = first, last, largest
        out[f"{name}_drift"] = last / first if first > 0 else None
        ok = ok and largest <= bound and last <= p.max_drift * first + DRIFT_FLOOR
    lost, rejected = trace.bad_frames()
    in_faults = trace.bad_in_faults
    if trace._bad_at_fault is not None:  # the run ended while a fault settled
        in_faults = [
            in_faults[0] + lost - trace._bad_at_fault[0],
            in_faults[1] + rejected - trace._bad_at_fault[1],
        ]
    out["frames_lost_clean"] = lost - in_faults[0]
    out["frames_rejected_clean"] = rejected - in_faults[1]
    out["frames_lost_in_faults"], out["frames_rejected_in_faults"] = in_faults
    e2e = [s for s in trace.rx if s.spec.e2e is not None]
    received = [sum(n for st, n in s.counts.items() if st.usable) for s in e2e]
    received = [n for n in received if n > 0]  # not the messages nobody sent (SecOC off)
    out["counter_wraps_min"] = min(received) // COUNTER_MODULO if received else 0
    ok = ok and out["frames_lost_clean"] == 0 and out["frames_rejected_clean"] == 0
    ok = ok and out["counter_wraps_min"] > 0
    ok = _dtc_verdict(trace, p, out) and ok
    out["verdict"] = "pass" if ok else "fail"
    return out


def _dtc_verdict(trace: StreamTrace, p: SoakParams, out: dict[str, Any]) -> bool:
    out["active_dtcs_end"] = trace.active_dtcs
    out["esp_state_end"] = EspState(trace.esp_state).name.lower()
    ok = out["esp_state_end"] in ("ready", "intervening")
    if trace.dtcs_end is None:
        return ok and out["active_dtcs_end"] == 0
    start = trace.dtcs_start or []
    out["dtcs_start"] = sorted(str(d["code"]) for d in start)
    out["dtcs_end"] = sorted(str(d["code"]) for d in trace.dtcs_end)
    out["dtcs_active_end"] = sorted(str(d["code"]) for d in trace.dtcs_end if d["test_failed"])
    windows = [(a, b + p.settle_s + 1.0) for a, b, _ in trace.faults]

    def explained(t: Any) -> bool:
        return t is None or any(a <= float(t) <= b for a, b in windows)

    out["dtcs_unexplained"] = sorted(
        str(d["code"])
        for d in trace.dtcs_end
        if not (explained(d["first_failed_s"]) and explained(d["last_failed_s"]))
    )
    return (
        ok and not out["dtcs_start"] and not out["dtcs_active_end"] and not out["dtcs_unexplained"]
    )
