"""Diagnostic trouble codes: definitions, the ISO 14229 status byte, and the DTC memory.

Codes follow SAE J2012 (U = network, C = chassis). Memory persists until :meth:`clear`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

# ISO 14229-1 DTC status bits
TEST_FAILED = 0x01
TEST_FAILED_THIS_CYCLE = 0x02
PENDING = 0x04
CONFIRMED = 0x08
TEST_FAILED_SINCE_CLEAR = 0x20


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

    @property
    def active(self) -> bool:
        return bool(self.status & TEST_FAILED)

    @property
    def confirmed(self) -> bool:
        return bool(self.status & CONFIRMED)


@dataclass
class DtcMemory:
    """Status and occurrence times per DTC; ``report`` once per cycle per test."""

    confirm_s: float
    records: dict[str, DtcRecord] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.records:
            self.records = {key: DtcRecord(d) for key, d in DTCS.items()}

    def report(self, key: str, failed: bool, now: float) -> None:
        """Result of test ``key`` at ``now``: sets/clears testFailed; confirms after confirm_s."""
        rec = self.records[key]
        if failed:
            if not rec.active:
                rec.occurrences += 1
                rec.failing_since_s = now
            if rec.first_failed_s is None:
                rec.first_failed_s = now
            rec.last_failed_s = now
            rec.status |= TEST_FAILED | TEST_FAILED_THIS_CYCLE | PENDING | TEST_FAILED_SINCE_CLEAR
            since = rec.failing_since_s if rec.failing_since_s is not None else now
            if now - since >= self.confirm_s - 1e-9:
                rec.status |= CONFIRMED
        else:
            rec.status &= ~TEST_FAILED
            rec.failing_since_s = None

    def active(self) -> list[DtcRecord]:
        return [r for r in self.records.values() if r.active]

    def stored(self) -> list[DtcRecord]:
        """Every DTC that has failed since the last clear."""
        return [r for r in self.records.values() if r.status & TEST_FAILED_SINCE_CLEAR]

    def clear(self) -> None:
        self.records = {key: DtcRecord(d) for key, d in DTCS.items()}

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
