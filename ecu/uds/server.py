"""espsim's UDS (ISO 14229-1) server: one request in, its response out. Pure but for the
optional non-volatile DTC file (:mod:`~espsim.ecu.uds.nvm`).

The transport (ISO-TP) hands :meth:`UdsServer.handle` each complete request with the ECU's
time and takes the response; :meth:`UdsServer.poll` (every ECU poll) returns responses due
without a new request (the final response after a 0x78), ends a session after S3 without a
request, follows the actuator test and saves the DTC memory. Session rules: a change of session
locks SecurityAccess again; the default session switches DTC setting back on and stops the
actuator test. Services, sub-functions, conditions and negative responses: the README's
"Diagnostics (UDS)" section.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Callable
from dataclasses import replace

from espsim.ecu.uds import dtc_services
from espsim.ecu.uds.codes import (
    BUSY_REPEAT_REQUEST,
    CLEAR_DIAGNOSTIC_INFORMATION,
    CONDITIONS_NOT_CORRECT,
    CONTROL_DTC_SETTING,
    DEFAULT_SESSION,
    DIAGNOSTIC_SESSION_CONTROL,
    ECU_RESET,
    EXTENDED_SESSION,
    FUNCTIONAL_SILENT,
    GENERAL_REJECT,
    INCORRECT_LENGTH,
    NEGATIVE_RESPONSE,
    READ_DATA_BY_IDENTIFIER,
    READ_DTC_INFORMATION,
    REQUEST_OUT_OF_RANGE,
    RESPONSE_PENDING,
    RESPONSE_TOO_LONG,
    ROUTINE_CONTROL,
    SECURITY_ACCESS,
    SERVICE_NOT_SUPPORTED,
    SERVICE_NOT_SUPPORTED_IN_ACTIVE_SESSION,
    SUBFUNCTION_NOT_SUPPORTED,
    SUPPRESS_POSITIVE,
    TESTER_PRESENT,
    WRITE_DATA_BY_IDENTIFIER,
    NrcError,
    check_length,
    negative,
    positive,
)
from espsim.ecu.uds.config import UdsConfig
from espsim.ecu.uds.dids import (
    ASCII_LENGTHS,
    LIVE_LENGTHS,
    PART_NUMBER,
    SERIAL_NUMBER,
    SOFTWARE_VERSION,
    VIN,
    ascii_field,
    live_data,
    software_version,
    valid_vin,
)
from espsim.ecu.uds.nvm import DtcStore
from espsim.ecu.uds.routines import ActuatorTestRoutine
from espsim.ecu.uds.security import SecurityLevel
from espsim.ecu.uds.view import EcuDiagnostics, LiveValues

__all__ = ["EcuDiagnostics", "UdsConfig", "UdsServer"]

log = logging.getLogger(__name__)

Handler = Callable[[bytes, float], bytes]

WITH_SUBFUNCTION = frozenset(
    {
        DIAGNOSTIC_SESSION_CONTROL,
        ECU_RESET,
        SECURITY_ACCESS,
        ROUTINE_CONTROL,
        TESTER_PRESENT,
        CONTROL_DTC_SETTING,
    }
)
"""Services whose sub-function byte carries the suppress-positive-response bit."""
EXTENDED_ONLY = frozenset({SECURITY_ACCESS, WRITE_DATA_BY_IDENTIFIER, CONTROL_DTC_SETTING})
"""Services answered 0x7F in the default session."""
HARD_RESET = 0x01
SOFT_RESET = 0x03


class UdsServer:
    """The ECU's UDS server over ``ecu`` (see :class:`~espsim.ecu.uds.view.EcuDiagnostics`)."""

    def __init__(self, ecu: EcuDiagnostics, config: UdsConfig | None = None) -> None:
        self.ecu = ecu
        cfg = self.config = config if config is not None else UdsConfig()
        ident = replace(cfg.identification)
        if not ident.software_version:
            ident.software_version = software_version()
        self.identification = ident
        self.session = DEFAULT_SESSION
        self.security = SecurityLevel(cfg.security_seed, cfg.security_delay_s)
        self.actuator_test = ActuatorTestRoutine(cfg.actuator_max_bar, cfg.actuator_max_s)
        self._last_request_s: float | None = None
        self._pending: tuple[float, int, Callable[[], bytes]] | None = None
        """(due time, service, the action that makes the final response) after a 0x78"""
        self._reset_due = False
        self.store = None if cfg.dtc_file is None else DtcStore(cfg.dtc_file)
        self._saved_revision: int | None = None
        self._last_save_s: float | None = None
        if self.store is not None:
            loaded = self.store.load(ecu.dtcs)
            if loaded is not None and loaded.vin is not None:
                ident.vin = loaded.vin
            dtcs = ecu.dtcs
            self._saved_revision = None if dtcs is None else dtcs.revision
        self._handlers: dict[int, Handler] = {
            DIAGNOSTIC_SESSION_CONTROL: self._session_control,
            ECU_RESET: self._ecu_reset,
            CLEAR_DIAGNOSTIC_INFORMATION: self._clear,
            READ_DTC_INFORMATION: self._read_dtc,
            READ_DATA_BY_IDENTIFIER: self._read_data,
            SECURITY_ACCESS: self._security_access,
            WRITE_DATA_BY_IDENTIFIER: self._write_data,
            ROUTINE_CONTROL: self._routine_control,
            TESTER_PRESENT: self._tester_present,
            CONTROL_DTC_SETTING: self._control_dtc_setting,
        }

    # -- the contract ----------------------------------------------------------------------
    def handle(self, request: bytes, now: float, *, functional: bool = False) -> bytes | None:
        """One complete UDS request (the ISO-TP payload) received at ``now`` (s, the ECU's
        clock); the response payload, or None when no response is sent (suppress-positive-
        response bit, or a functional request the ECU does not answer). Never raises."""
        try:
            response = self._respond(bytes(request), now)
        except Exception:  # a bug must not take the ECU down: answer generalReject
            log.exception("UDS request %s failed", bytes(request).hex())
            response = negative(request[0], GENERAL_REJECT) if request else None
        if (
            functional
            and response is not None
            and len(response) == 3
            and response[0] == NEGATIVE_RESPONSE
            and response[2] in FUNCTIONAL_SILENT
        ):
            return None
        return response

    def poll(self, now: float) -> list[bytes]:
        """Responses due at ``now`` without a new request; S3 timeout, the actuator test's
        progress, the reset after its response, saving the DTC memory."""
        out: list[bytes] = []
        try:
            self._poll(now, out)
        except Exception:
            log.exception("UDS poll at t=%.3f s failed", now)
        return out

    def flush(self, now: float) -> None:
        """Save DTC-memory changes not yet in the file (call when the ECU stops)."""
        self._save(now, force=True)

    # -- dispatch --------------------------------------------------------------------------
    def _respond(self, request: bytes, now: float) -> bytes | None:
        if not request:
            return None
        sid = request[0]
        self._last_request_s = now
        if self._pending is not None:
            return negative(sid, BUSY_REPEAT_REQUEST)
        handler = self._handlers.get(sid)
        if handler is None:
            return negative(sid, SERVICE_NOT_SUPPORTED)
        if sid in EXTENDED_ONLY and self.session == DEFAULT_SESSION:
            return negative(sid, SERVICE_NOT_SUPPORTED_IN_ACTIVE_SESSION)
        suppress = False
        if sid in WITH_SUBFUNCTION:
            if len(request) < 2:
                return negative(sid, INCORRECT_LENGTH)
            suppress = bool(request[1] & SUPPRESS_POSITIVE)
            request = bytes((sid, request[1] & 0x7F)) + request[2:]
        try:
            response = handler(request, now)
        except NrcError as nrc:
            return negative(sid, nrc.code)
        if len(response) > self.config.max_response_bytes:
            return negative(sid, RESPONSE_TOO_LONG)
        if suppress and response[0] != NEGATIVE_RESPONSE:
            return None
        return response

    def _defer(self, now: float, sid: int, action: Callable[[], bytes]) -> bytes:
        """Run ``action`` now if it fits in P2, else answer 0x78 and run it from poll()."""
        delay = self.config.nvm_write_s
        if delay <= self.config.p2_s:
            return action()
        self._pending = (now + delay, sid, action)
        return negative(sid, RESPONSE_PENDING)

    def _poll(self, now: float, out: list[bytes]) -> None:
        pending = self._pending
        if pending is not None and now >= pending[0] - 1e-9:
            self._pending = None
            self._last_request_s = now
            try:
                out.append(pending[2]())
            except NrcError as nrc:
                out.append(negative(pending[1], nrc.code))
        if self._reset_due:
            self._reset_due = False
            self._save(now, force=True)
            self._to_default()
            self.ecu.reset()
        if (
            self.session != DEFAULT_SESSION
            and self._last_request_s is not None
            and now - self._last_request_s > self.config.s3_s
            and self._pending is None
        ):
            log.info("UDS: S3 timeout at t=%.3f s, back to the default session", now)
            self._to_default()
        self.actuator_test.poll(self.ecu, now)
        self._save(now)

    def _save(self, now: float, force: bool = False) -> None:
        dtcs = self.ecu.dtcs
        if self.store is None or dtcs is None or dtcs.revision == self._saved_revision:
            return
        last = self._last_save_s
        if not force and last is not None and now - last < self.config.nvm_save_interval_s:
            return
        self.store.save(dtcs, self.identification.vin)
        self._saved_revision = dtcs.revision
        self._last_save_s = now

    # -- sessions --------------------------------------------------------------------------
    def _to_default(self) -> None:
        self.session = DEFAULT_SESSION
        self.security.lock()
        dtcs = self.ecu.dtcs
        if dtcs is not None:
            dtcs.recording = True
        self.actuator_test.stop(self.ecu)

    def _session_control(self, req: bytes, now: float) -> bytes:
        check_length(req, 2)
        session = req[1]
        if session not in (DEFAULT_SESSION, EXTENDED_SESSION):
            # programming (0x02) too: espsim has no boot loader
            raise NrcError(SUBFUNCTION_NOT_SUPPORTED)
        if session == DEFAULT_SESSION:
            self._to_default()
        else:
            self.session = session
            self.security.lock()
        p2 = round(self.config.p2_s * 1000)
        p2_star = round(self.config.p2_star_s * 100)
        return positive(DIAGNOSTIC_SESSION_CONTROL, session, struct.pack(">HH", p2, p2_star))

    def _tester_present(self, req: bytes, now: float) -> bytes:
        check_length(req, 2)
        if req[1] != 0x00:
            raise NrcError(SUBFUNCTION_NOT_SUPPORTED)
        return positive(TESTER_PRESENT, 0x00)

    def _ecu_reset(self, req: bytes, now: float) -> bytes:
        check_length(req, 2)
        if req[1] not in (HARD_RESET, SOFT_RESET):
            raise NrcError(SUBFUNCTION_NOT_SUPPORTED)
        self._reset_due = True  # after the response: the next poll restarts the ESP function
        return positive(ECU_RESET, req[1])

    # -- data identifiers ------------------------------------------------------------------
    def _read_data(self, req: bytes, now: float) -> bytes:
        if len(req) < 3 or len(req) % 2 == 0:
            raise NrcError(INCORRECT_LENGTH)
        live: LiveValues | None = None
        out = bytearray((READ_DATA_BY_IDENTIFIER + 0x40,))
        found = False
        for i in range(1, len(req), 2):
            did = (req[i] << 8) | req[i + 1]
            if did in ASCII_LENGTHS:
                data = ascii_field(self._ident(did), ASCII_LENGTHS[did])
            elif did in LIVE_LENGTHS:
                if live is None:
                    live = self.ecu.live()
                data = live_data(did, live)
            else:  # ISO 14229-1: unsupported DIDs are left out; 0x31 when none is supported
                continue
            found = True
            out += req[i : i + 2] + data
            if len(out) > self.config.max_response_bytes:
                raise NrcError(RESPONSE_TOO_LONG)
        if not found:
            raise NrcError(REQUEST_OUT_OF_RANGE)
        return bytes(out)

    def _ident(self, did: int) -> str:
        ident = self.identification
        if did == VIN:
            return ident.vin
        if did == PART_NUMBER:
            return ident.part_number
        if did == SERIAL_NUMBER:
            return ident.serial_number
        assert did == SOFTWARE_VERSION
        return ident.software_version

    def _write_data(self, req: bytes, now: float) -> bytes:
        if len(req) < 4:
            raise NrcError(INCORRECT_LENGTH)
        did = (req[1] << 8) | req[2]
        if did != VIN:
            raise NrcError(REQUEST_OUT_OF_RANGE)  # unknown or read-only
        data = req[3:]
        if len(data) != ASCII_LENGTHS[VIN]:
            raise NrcError(INCORRECT_LENGTH)
        if not valid_vin(data):
            raise NrcError(REQUEST_OUT_OF_RANGE)
        self.identification.vin = data.decode("ascii")
        if self.store is not None:
            self.store.save(self.ecu.dtcs, self.identification.vin)
        return positive(WRITE_DATA_BY_IDENTIFIER, req[1:3])

    # -- security, routines ----------------------------------------------------------------
    def _security_access(self, req: bytes, now: float) -> bytes:
        level = req[1]
        if level == 0x01:
            check_length(req, 2)
            return positive(SECURITY_ACCESS, 0x01, self.security.request_seed(now))
        if level == 0x02:
            check_length(req, 6)
            self.security.send_key(req[2:6], now)
            return positive(SECURITY_ACCESS, 0x02)
        raise NrcError(SUBFUNCTION_NOT_SUPPORTED)

    def _routine_control(self, req: bytes, now: float) -> bytes:
        return self.actuator_test.control(
            req,
            now,
            self.ecu,
            extended=self.session == EXTENDED_SESSION,
            unlocked=self.security.unlocked,
        )

    # -- DTCs ------------------------------------------------------------------------------
    def _read_dtc(self, req: bytes, now: float) -> bytes:
        return dtc_services.read_dtc_information(self.ecu.dtcs, req)

    def _clear(self, req: bytes, now: float) -> bytes:
        check_length(req, 4)
        if req[1:4] != b"\xff\xff\xff":
            raise NrcError(REQUEST_OUT_OF_RANGE)  # espsim clears only all groups
        dtcs = self.ecu.dtcs
        if dtcs is None:
            raise NrcError(CONDITIONS_NOT_CORRECT)

        def clear() -> bytes:
            dtcs.clear()
            if self.store is not None:
                self.store.save(dtcs, self.identification.vin)
                self._saved_revision = dtcs.revision
            return positive(CLEAR_DIAGNOSTIC_INFORMATION)

        return self._defer(now, CLEAR_DIAGNOSTIC_INFORMATION, clear)

    def _control_dtc_setting(self, req: bytes, now: float) -> bytes:
        return dtc_services.control_dtc_setting(self.ecu.dtcs, req)
