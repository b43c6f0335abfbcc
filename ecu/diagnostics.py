"""Diagnostic trouble codes: definitions, the ISO 14229 status byte, and the DTC memory.

Codes follow SAE J2012 (U = network, C = chassis). Memory persists until :meth:`clear`.

``DtcRecord.status`` keeps the bits the memory has always set (0x01 0x02 0x04 0x08 0x20);
:attr:`DtcRecord.uds_status` adds the test-not-completed bits (0x10, 0x40) and
warningIndicatorRequested (0x80) for UDS. A DTC's first failure after a clear stores a
snapshot (:class:`Snapshot`: the ECU's values then, set each cycle in
:attr:`DtcMemory.environment`). While :attr:`DtcMemory.recording` is False (UDS
ControlDTCSetting off) reports change nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

# ISO 14229-1 DTC status bits
TEST_FAILED = 0x01
TEST_FAILED_THIS_CYCLE = 0x02
PENDING = 0x04
CONFIRMED = 0x08
TEST_NOT_COMPLETED_SINCE_CLEAR = 0x10
TEST_FAILED_SINCE_CLEAR = 0x20
TEST_NOT_COMPLETED_THIS_CYCLE = 0x40
WARNING_INDICATOR = 0x80
STATUS_AVAILABILITY = 0xFF
"""The status bits :attr:`DtcRecord.uds_status` supports (all eight)."""


class Snapshot(NamedTuple):
    """The ECU's values when a DTC first failed (SI units)."""

    speed_mps: float
    yaw_rate_rad_s: float
    lat_accel_mps2: float
    esp_state: int
    """the ESP_State value (:class:`~espsim.ecu.esp.EspState`) of the cycle before"""


NO_SNAPSHOT = Snapshot(0.0, 0.0, 0.0, 0)


@dataclass(frozen=True)
class DtcDefinition:
    key: str
    code: str
    """SAE J2012 text form, e.g. U0126"""
    text: str

    @property
    def number(self) -> int:
        """The 3-byte UDS DTC number (2-byte J2012 code, failure type byte 0x00)."""
        system = "PCBU".index(self.code[0])
        value = (system << 14) | (int(self.code[1], 16) << 12) | int(self.code[2:5], 16)
        return value << 8


DTCS: dict[str, DtcDefinition] = {
    d.key: d
    for d in (
        DtcDefinition("sas_lost", "U0126", "Lost communication with steering angle sensor module"),
        DtcDefinition("imu_lost", "U0123", "Lost communication with yaw rate sensor module"),
        DtcDefinition(
            "wss_lost", "U0121", "Lost communication with wheel speed sensors (ABS module)"
        ),
        DtcDefinition("hcu_lost", "U0129", "Lost communication with brake system control module"),
        DtcDefinition("ems_lost", "U0100", "Lost communication with ECM/PCM A (engine ECU)"),
        DtcDefinition("yaw_implausible", "C0196", "Yaw rate sensor: signal implausible"),
        DtcDefinition("steering_implausible", "C0455", "Steering angle sensor: signal implausible"),
        DtcDefinition(
            "master_cylinder_implausible",
            "C0131",
            "Master-cylinder pressure sensor: signal implausible",
        ),
    )
}


@dataclass
class DtcRecord:
    definition: DtcDefinition
    status: int = 0
    first_failed_s: float | None = None
    last_failed_s: float | None = None
    occurrences: int = 0
    failing_since_s: float | None = None
    snapshot: Snapshot | None = None
    """The values at the first failure since the last clear."""
    tested_since_clear: bool = False
    tested_this_cycle: bool = False
    """Tested in this operation cycle (since the ECU started or was reset)."""
    failing: bool = False
    """The test's last result, also while the memory does not record (the fault reaction)."""

    @property
    def active(self) -> bool:
        return bool(self.status & TEST_FAILED)

    @property
    def uds_status(self) -> int:
        """The ISO 14229-1 status byte: :attr:`status` with bits 0x10, 0x40 and 0x80."""
        status = self.status
        if not self.tested_since_clear:
            status |= TEST_NOT_COMPLETED_SINCE_CLEAR
        if not self.tested_this_cycle:
            status |= TEST_NOT_COMPLETED_THIS_CYCLE
        if status & TEST_FAILED:  # espsim's lamp is on while any DTC is active
            status |= WARNING_INDICATOR
        return status

    @property
    def confirmed(self) -> bool:
        return bool(self.status & CONFIRMED)


@dataclass
class DtcMemory:
    """Status and occurrence times per DTC; ``report`` once per cycle per test."""

    confirm_s: float
    records: dict[str, DtcRecord] = field(default_factory=dict)
    environment: Snapshot = NO_SNAPSHOT
    """The ECU's values this cycle, stored as a DTC's snapshot at its first failure."""
    recording: bool = True
    """False: reports change nothing (UDS ControlDTCSetting off)."""
    revision: int = 0
    """Counts the changes of statuses and occurrences (a non-volatile store saves on change)."""

    def __post_init__(self) -> None:
        if not self.records:
            self.records = {key: DtcRecord(d) for key, d in DTCS.items()}

    def report(self, key: str, failed: bool, now: float) -> None:
        """Result of test ``key`` at ``now``: sets/clears testFailed; confirms after confirm_s."""
        rec = self.records[key]
        rec.failing = failed
        if not self.recording:
            return
        before = rec.status
        if not rec.tested_this_cycle:
            rec.tested_this_cycle = rec.tested_since_clear = True
            self.revision += 1
        if failed:
            if not rec.active:
                rec.occurrences += 1
                rec.failing_since_s = now
                self.revision += 1
            if rec.first_failed_s is None:
                rec.first_failed_s = now
                rec.snapshot = self.environment
            elif rec.failing_since_s is None:  # still failing from the last operation cycle
                rec.failing_since_s = now
            rec.last_failed_s = now
            rec.status |= TEST_FAILED | TEST_FAILED_THIS_CYCLE | PENDING | TEST_FAILED_SINCE_CLEAR
            since = rec.failing_since_s if rec.failing_since_s is not None else now
            if now - since >= self.confirm_s - 1e-9:
                rec.status |= CONFIRMED
        else:
            rec.status &= ~TEST_FAILED
            rec.failing_since_s = None
        if rec.status != before:
            self.revision += 1

    def active(self) -> list[DtcRecord]:
        return [r for r in self.records.values() if r.active]

    def any_failing(self) -> bool:
        """A DTC is active; while the memory does not record, a test failed at its last report
        (ControlDTCSetting freezes the memory, not the ECU's reaction to a fault)."""
        if self.recording:
            return any(r.active for r in self.records.values())
        return any(r.failing for r in self.records.values())

    def stored(self) -> list[DtcRecord]:
        """Every DTC that has failed since the last clear."""
        return [r for r in self.records.values() if r.status & TEST_FAILED_SINCE_CLEAR]

    def clear(self) -> None:
        self.records = {key: DtcRecord(d) for key, d in DTCS.items()}
        self.revision += 1

    def new_operation_cycle(self) -> None:
        """The ECU (re)started: testFailedThisOperationCycle off, every test not completed this
        cycle; a DTC still failing counts its time to confirmation from its next report."""
        for rec in self.records.values():
            rec.status &= ~TEST_FAILED_THIS_CYCLE
            rec.tested_this_cycle = False
            rec.failing_since_s = None
        self.revision += 1

    def snapshot(self) -> list[dict[str, object]]:
        """Stored DTCs as JSON-ready dicts."""
        return [
            {
                "code": r.definition.code,
                "text": r.definition.text,
                "status": r.status,
                "test_failed": r.active,
                "confirmed": r.confirmed,
                "first_failed_s": r.first_failed_s,
                "last_failed_s": r.last_failed_s,
                "occurrences": r.occurrences,
            }
            for r in self.stored()
        ]


class Debounce:
    """True once ``condition`` has held for ``hold_s``; False as soon as it does not."""

    def __init__(self, hold_s: float) -> None:
        self.hold_s = hold_s
        self._since: float | None = None

    def update(self, condition: bool, now: float) -> bool:
        if not condition:
            self._since = None
            return False
        if self._since is None:
            self._since = now
        return now - self._since >= self.hold_s - 1e-9
