"""Non-volatile DTC memory emulation: the DTC memory (and a written VIN) in one JSON file.

Saved atomically (a temporary file in the same folder, then ``os.replace``), loaded when the
server starts; a DTC first failed in an earlier run keeps its times in that run's clock. A
loaded memory starts a new operation cycle (:meth:`DtcMemory.new_operation_cycle`). A file
that cannot be read or does not hold a DTC memory is an :class:`~espsim.dbc.errors.EspsimError`
naming it; a missing file is an empty memory.
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

from espsim.dbc.errors import EspsimError
from espsim.ecu.diagnostics import DtcMemory, Snapshot

log = logging.getLogger(__name__)

FORMAT = "espsim-dtc-memory"
VERSION = 1


@dataclass(frozen=True)
class StoredState:
    """What a file held besides the DTCs (loaded into the memory directly)."""

    vin: str | None


def _optional_float(value: object) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"expected a number or null, got {value!r}")
    return float(value)


def _int(value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"expected an integer, got {value!r}")
    return value


class DtcStore:
    """The DTC memory's file at ``path``."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)

    def save(self, memory: DtcMemory | None, vin: str | None = None) -> None:
        """Write ``memory`` (None: an ECU without one) and ``vin`` atomically."""
        records = {}
        for key, rec in ({} if memory is None else memory.records).items():
            records[key] = {
                "code": rec.definition.code,
                "status": rec.status,
                "first_failed_s": rec.first_failed_s,
                "last_failed_s": rec.last_failed_s,
                "occurrences": rec.occurrences,
                "tested_since_clear": rec.tested_since_clear,
                "snapshot": None if rec.snapshot is None else list(rec.snapshot),
            }
        text = json.dumps({"format": FORMAT, "version": VERSION, "vin": vin, "dtcs": records})
        folder = self.path.parent
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", dir=folder)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def load(self, memory: DtcMemory | None) -> StoredState | None:
        """Fill ``memory`` from the file; None if there is none (the memory stays empty)."""
        if not self.path.exists():
            return None
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
            if not isinstance(data, dict) or data.get("format") != FORMAT:
                raise ValueError(f"not an {FORMAT} file")
            if data.get("version") != VERSION:
                raise ValueError(f"version {data.get('version')!r}, this espsim reads {VERSION}")
            vin = data.get("vin")
            if vin is not None and not isinstance(vin, str):
                raise ValueError(f"vin: expected a string, got {vin!r}")
            dtcs = data.get("dtcs")
            if not isinstance(dtcs, dict):
                raise ValueError("no 'dtcs' table")
            if memory is not None:
                self._fill(memory, dtcs)
        except (OSError, UnicodeDecodeError, ValueError, TypeError, KeyError) as exc:
            raise EspsimError(f"DTC memory file {self.path}: cannot be loaded: {exc}") from exc
        return StoredState(vin)

    @staticmethod
    def _fill(memory: DtcMemory, dtcs: dict[str, object]) -> None:
        for key, entry in dtcs.items():
            rec = memory.records.get(key)
            if rec is None:
                log.warning("DTC memory file: unknown DTC %r ignored", key)
                continue
            if not isinstance(entry, dict):
                raise ValueError(f"{key}: expected a table, got {entry!r}")
            rec.status = _int(entry["status"]) & 0x2F
            rec.first_failed_s = _optional_float(entry["first_failed_s"])
            rec.last_failed_s = _optional_float(entry["last_failed_s"])
            rec.occurrences = _int(entry["occurrences"])
            rec.tested_since_clear = bool(entry["tested_since_clear"])
            snap = entry["snapshot"]
            if snap is None:
                rec.snapshot = None
            else:
                if not isinstance(snap, list) or len(snap) != 4:
                    raise ValueError(f"{key}: snapshot: expected 4 values, got {snap!r}")
                speed, yaw, ay = (float(_optional_float(v) or 0.0) for v in snap[:3])
                rec.snapshot = Snapshot(speed, yaw, ay, _int(snap[3]))
        memory.new_operation_cycle()
