"""A run's trace in bounded memory, for long runs (soak scenarios): :class:`StreamTrace`.

Where :class:`~espsim.hil.report.trace.Trace` keeps every decoded frame (the evaluations of
the short scenarios need them all), a stream trace checks and decodes each frame as it comes
and keeps only, per recorded message, a min/max envelope of fixed size
(:class:`~espsim.hil.report.envelope.Envelope`), the full-resolution windows around events
(:class:`~espsim.hil.report.envelope.Windows`: ESP interventions, active-DTC changes, the
faults a run reports with :meth:`StreamTrace.mark`) and running statistics: the estimator
errors against the plant's truth per epoch, and the frames lost or rejected outside faults.
Its memory does not depend on the run's length.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import can
import numpy as np

from espsim.dbc import Codec, Receiver
from espsim.dbc.units import KPH_PER_MPS
from espsim.hil.report.envelope import Envelope, Windows
from espsim.hil.report.trace import receiver_counts
from espsim.hil.scenarios.estimates import ESTIMATE_FROM_MPS

RECORDED: dict[str, tuple[str, ...]] = {
    "SAS_SteeringAngle": ("SAS_SteeringWheelAngle",),
    "IMU_YawRateAccel": ("IMU_YawRate", "IMU_LatAccel", "IMU_LongAccel"),
    "ESP_Status": (
        "ESP_State",
        "ESP_ActiveDTCs",
        "ESP_VehicleSpeed",
        "ESP_SideSlipAngle",
        "ESP_YawRateRef",
        "ESP_YawMomentReq",
    ),
    "HCU_BrakePressure": (
        "HCU_PressureFL",
        "HCU_PressureFR",
        "HCU_PressureRL",
        "HCU_PressureRR",
        "HCU_MasterCylinderPressure",
    ),
    "ESP_BrakeRequest": (
        "BrkReq_PressureFL",
        "BrkReq_PressureFR",
        "BrkReq_PressureRL",
        "BrkReq_PressureRR",
    ),
}
"""The messages and signals a stream trace keeps a picture of (the run report's)."""
TRUTH_COLUMNS: dict[str, tuple[str, ...]] = {
    "IMU_YawRateAccel": ("true_yaw_rate_deg_s",),
    "ESP_Status": ("true_speed_kph", "true_side_slip_deg", "x_m", "y_m"),
}
"""Columns from the plant's truth added to a message's samples (lockstep runs)."""
ERRORS = ("speed_mps", "yaw_rate_deg_s", "side_slip_deg")
"""The estimator errors a stream trace follows: ESP_VehicleSpeed against the true speed,
IMU_YawRate (what the ESP controls on) against the true yaw rate, ESP_SideSlipAngle
against the true side slip."""
STATE_INIT, STATE_INTERVENING, STATE_DEGRADED = 0, 2, 3
"""``ESP_Status.ESP_State`` values (:class:`~espsim.ecu.esp.EspState`)."""
CHUNK = 256
"""Frames of one message gathered before they go into the envelope and windows at once."""

Truth = Callable[[], tuple[float, float, float, float, float]]
"""The plant's state now: (speed m/s, yaw rate rad/s, side slip rad, x m, y m)."""


class StreamTrace:
    """Listens to frames (``on_frame``) like a :class:`~espsim.hil.report.trace.Trace`, in
    memory that does not grow with the run: see the module. ``truth`` (lockstep) gives the
    plant's state at each frame; ``settle_s`` after a fault ends still counts as faulted."""

    def __init__(
        self,
        codec: Codec,
        truth: Truth | None = None,
        *,
        epoch_s: float = 600.0,
        settle_s: float = 5.0,
        capacity: int = 2048,
        windows: Windows | None = None,
    ) -> None:
        self.codec = codec
        self._rx = codec.receiver()
        self.truth = truth
        self.epoch_s = epoch_s
        self.settle_s = settle_s
        self.windows = windows or Windows()
        self.columns = {
            m: (*s, *(TRUTH_COLUMNS.get(m, ()) if truth else ())) for m, s in RECORDED.items()
        }
        self.envelopes = {m: Envelope(len(c), capacity) for m, c in self.columns.items()}
        self._rows: dict[str, list[list[float]]] = {m: [] for m in RECORDED}
        self._times: dict[str, list[float]] = {m: [] for m in RECORDED}
        self.start_s: float | None = None
        self.last_s = 0.0
        self._state = STATE_INIT
        self._dtcs = 0
        self.faults: list[tuple[float, float, str]] = []
        """(start s, end s, label) of every fault the run reported."""
        self._quiet_until = -math.inf
        self._faulted = False
        self._bad_at_fault: tuple[int, int] | None = None
        self.bad_in_faults = [0, 0]
        """Frames lost and rejected while a fault (and its settling time) lasted."""
        self.epochs: dict[int, np.ndarray] = {}
        """Per epoch (index of ``epoch_s``): per error of :data:`ERRORS` the clean samples'
        count, sum of squares and largest magnitude (shape (3, 3))."""
        self.dtcs_start: list[dict[str, Any]] | None = None
        self.dtcs_end: list[dict[str, Any]] | None = None
        """The ECU's DTC memory at its first Ready cycle and at the end, where the run can
        read it (lockstep)."""

    # -- recording ---------------------------------------------------------------------
    @property
    def rx(self) -> Receiver:
        return self._rx

    def on_frame(self, msg: can.Message, now: float) -> None:
        """Check and decode one frame received at ``now``; keep what the picture needs."""
        status = self._rx.receive(msg, now)
        if status is None or not status.usable:
            return
        spec = self.codec.network.by_frame_id(msg.arbitration_id, msg.is_extended_id)
        assert spec is not None
        name = spec.name
        if self.start_s is None:
            self.start_s = now
        self.last_s = now
        signals = RECORDED.get(name)
        if signals is None:
            return
        values = self._rx[name].values
        row = [float(values[s]) for s in signals]
        if self.truth is not None and name in TRUTH_COLUMNS:
            speed, yaw, beta, x, y = self.truth()
            if name == "ESP_Status":
                row += [speed * KPH_PER_MPS, math.degrees(beta), x, y]
            else:
                row.append(math.degrees(yaw))
        if name == "ESP_Status":
            self._status(now, int(row[0]), int(row[1]))
        clean = 1.0 if self._clean(now) else 0.0
        row.append(clean)
        rows = self._rows[name]
        rows.append(row)
        self._times[name].append(now)
        if len(rows) >= CHUNK:
            self._flush(name)

    def _status(self, now: float, state: int, dtcs: int) -> None:
        if state == STATE_INTERVENING and self._state != STATE_INTERVENING:
            self.mark(now, "intervention")
        if dtcs != self._dtcs:
            self.mark(now, f"active DTCs {self._dtcs} -> {dtcs}")
            self._dtcs = dtcs
        self._state = state

    def _clean(self, now: float) -> bool:
        """Whether a sample at ``now`` counts for the running statistics: no fault then or
        within ``settle_s`` before, the ESP past Init and not degraded."""
        if self._faulted:
            return False
        if now < self._quiet_until:
            return False
        if self._bad_at_fault is not None:  # the settling time is over: book its bad frames
            lost, rejected = self.bad_frames()
            self.bad_in_faults[0] += lost - self._bad_at_fault[0]
            self.bad_in_faults[1] += rejected - self._bad_at_fault[1]
            self._bad_at_fault = None
        return self._state not in (STATE_INIT, STATE_DEGRADED)

    def _flush(self, name: str) -> None:
        rows, times = self._rows[name], self._times[name]
        if not rows:
            return
        t = np.asarray(times)
        block = np.asarray(rows)
        rows.clear()
        times.clear()
        values = block[:, :-1]
        self.envelopes[name].add(t, values)
        self.windows.add(name, t, values)
        if self.truth is not None:
            self._errors(name, t, values, block[:, -1] > 0.5)

    def _errors(self, name: str, t: np.ndarray, v: np.ndarray, clean: np.ndarray) -> None:
        cols = self.columns[name]
        everywhere = np.ones(t.shape, dtype=bool)
        if name == "ESP_Status":
            true_kph = v[:, cols.index("true_speed_kph")]
            speed = (v[:, cols.index("ESP_VehicleSpeed")] - true_kph) / KPH_PER_MPS
            beta = v[:, cols.index("ESP_SideSlipAngle")] - v[:, cols.index("true_side_slip_deg")]
            # side slip only where it is defined, as the scenarios' metrics judge it
            # (espsim.hil.scenarios.estimates: faster than ESTIMATE_FROM_MPS)
            moving = true_kph / KPH_PER_MPS > ESTIMATE_FROM_MPS
            errors = [(0, speed, everywhere), (2, beta, moving)]
        elif name == "IMU_YawRateAccel":
            yaw = v[:, cols.index("IMU_YawRate")] - v[:, cols.index("true_yaw_rate_deg_s")]
            errors = [(1, yaw, everywhere)]
        else:
            return
        epoch = np.floor(t / self.epoch_s).astype(np.int64)
        for e in np.unique(epoch[clean]):
            sel = clean & (epoch == e)
            stats = self.epochs.setdefault(int(e), np.zeros((len(ERRORS), 3)))
            for k, err, where in errors:
                x = err[sel & where]
                if x.size == 0:
                    continue
                stats[k, 0] += x.size
                stats[k, 1] += float(np.dot(x, x))
                stats[k, 2] = max(stats[k, 2], float(np.abs(x).max()))

    def flush(self) -> None:
        """Put every gathered frame into the picture (before reading it)."""
        for name in RECORDED:
            self._flush(name)
        self.windows.close_until(self.last_s)

    # -- events --------------------------------------------------------------------------
    def mark(self, at_s: float, label: str) -> None:
        """An event at ``at_s``: its window keeps the samples around it."""
        for name in RECORDED:
            self._flush(name)
        self.windows.close_until(at_s)
        self.windows.mark(at_s, label)

    def fault_started(self, at_s: float, label: str) -> None:
        """A fault the run injects starts: its samples are not clean, its bad frames booked."""
        self.mark(at_s, f"fault start: {label}")
        if self._bad_at_fault is None:
            self._bad_at_fault = self.bad_frames()
        self._faulted = True
        self.faults.append((at_s, math.inf, label))

    def fault_ended(self, at_s: float, label: str) -> None:
        self.mark(at_s, f"fault end: {label}")
        self._faulted = False
        self._quiet_until = at_s + self.settle_s
        if self.faults and self.faults[-1][2] == label:
            start = self.faults[-1][0]
            self.faults[-1] = (start, at_s, label)

    # -- reading -------------------------------------------------------------------------
    def bad_frames(self) -> tuple[int, int]:
        """(lost, rejected) frames of every message so far."""
        counts = receiver_counts(self._rx).values()
        return sum(c["lost"] for c in counts), sum(c["rejected"] for c in counts)

    @property
    def esp_state(self) -> int:
        """The latest ``ESP_State`` on the bus (Init before any)."""
        return self._state

    @property
    def active_dtcs(self) -> int:
        """The latest ``ESP_ActiveDTCs`` on the bus."""
        return self._dtcs

    @property
    def start(self) -> float:
        """Time of the first accepted frame (0 before any)."""
        return self.start_s if self.start_s is not None else 0.0

    def envelope(
        self, message: str, column: str
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(times, min, max, mean) of one recorded column, the whole run in bounded points."""
        self.flush()
        return self.envelopes[message].series(self.columns[message].index(column))

    def counts(self) -> dict[str, dict[str, int]]:
        """Per message: frames accepted, frames lost (counter gaps) and rejected."""
        return receiver_counts(self._rx)
