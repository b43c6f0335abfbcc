"""RoutineControl (0x31): routine 0x0200, the brake actuator test. Pure.

Start (0x01) with the option record ``wheel`` (uint8, 0..3 = FL FR RL RR), ``pressure``
(uint16, 0.1 bar, 0 < p ≤ 100 bar) and ``duration`` (uint16, 0.01 s, 0 < t ≤ 60 s): the ECU
requests that pressure on that wheel, then releases. Stop (0x02) releases at once. Results
(0x03): state, wheel, pressure (0.1 bar) and remaining time (0.01 s). The status record of
every positive response starts with the state: 0 never started, 1 running, 2 completed, 3
stopped, 4 aborted (the car moved, the ECU reset or left its ESP function).

Conditions: start and stop only in the extended session (0x7E), only unlocked (0x33), start
only at standstill (0x22) and not while running (0x24); stop and results before any start:
0x24. Leaving the extended session stops the test.
"""

from __future__ import annotations

import enum
import struct

from espsim.ecu.uds.codes import (
    CONDITIONS_NOT_CORRECT,
    INCORRECT_LENGTH,
    REQUEST_OUT_OF_RANGE,
    REQUEST_SEQUENCE_ERROR,
    ROUTINE_CONTROL,
    SECURITY_ACCESS_DENIED,
    SUBFUNCTION_NOT_SUPPORTED,
    SUBFUNCTION_NOT_SUPPORTED_IN_ACTIVE_SESSION,
    NrcError,
    check_length,
    positive,
)
from espsim.ecu.uds.view import EcuDiagnostics

ACTUATOR_TEST = 0x0200
START, STOP, RESULTS = 0x01, 0x02, 0x03
END_SLACK_S = 0.011
"""The ESP ends the test on its first 10 ms cycle at or after the end time."""


class TestState(enum.IntEnum):
    NEVER = 0
    RUNNING = 1
    COMPLETED = 2
    STOPPED = 3
    ABORTED = 4


class ActuatorTestRoutine:
    """Routine 0x0200's state; ``max_bar``, ``max_s``: the option record's upper bounds."""

    def __init__(self, max_bar: float = 100.0, max_s: float = 60.0) -> None:
        self.max_bar = max_bar
        self.max_s = max_s
        self.state = TestState.NEVER
        self.wheel = 0
        self.pressure_bar = 0.0
        self.end_s = 0.0
        self._now = 0.0

    def control(
        self, req: bytes, now: float, ecu: EcuDiagnostics, *, extended: bool, unlocked: bool
    ) -> bytes:
        """The response to RoutineControl request ``req`` (or raise its NRC)."""
        self._now = now
        if len(req) < 4:
            raise NrcError(INCORRECT_LENGTH)
        sub = req[1]
        if sub not in (START, STOP, RESULTS):
            raise NrcError(SUBFUNCTION_NOT_SUPPORTED)
        if sub != RESULTS and not extended:
            raise NrcError(SUBFUNCTION_NOT_SUPPORTED_IN_ACTIVE_SESSION)
        routine = (req[2] << 8) | req[3]
        if routine != ACTUATOR_TEST:
            raise NrcError(REQUEST_OUT_OF_RANGE)
        if sub != RESULTS and not unlocked:
            raise NrcError(SECURITY_ACCESS_DENIED)
        if sub == START:
            self._start(req, now, ecu)
        else:
            check_length(req, 4)
            if self.state is TestState.NEVER:
                raise NrcError(REQUEST_SEQUENCE_ERROR)
            if sub == STOP:
                if self.state is not TestState.RUNNING:
                    raise NrcError(REQUEST_SEQUENCE_ERROR)
                self.stop(ecu)
            else:
                self.poll(ecu, now)
                return positive(ROUTINE_CONTROL, req[1:4], self._results(now))
        return positive(ROUTINE_CONTROL, req[1:4], int(self.state))

    def _start(self, req: bytes, now: float, ecu: EcuDiagnostics) -> None:
        check_length(req, 9)
        wheel = req[4]
        pressure_bar = struct.unpack(">H", req[5:7])[0] / 10.0
        duration_s = struct.unpack(">H", req[7:9])[0] / 100.0
        if wheel > 3 or not 0.0 < pressure_bar <= self.max_bar or not 0 < duration_s <= self.max_s:
            raise NrcError(REQUEST_OUT_OF_RANGE)
        if self.state is TestState.RUNNING:
            raise NrcError(REQUEST_SEQUENCE_ERROR)
        end_s = now + duration_s
        if not ecu.standstill() or not ecu.start_actuator_test(wheel, pressure_bar, end_s):
            raise NrcError(CONDITIONS_NOT_CORRECT)
        self.state = TestState.RUNNING
        self.wheel, self.pressure_bar, self.end_s = wheel, pressure_bar, end_s

    def _results(self, now: float) -> bytes:
        remaining = max(0.0, self.end_s - now) if self.state is TestState.RUNNING else 0.0
        return struct.pack(
            ">BBHH",
            int(self.state),
            self.wheel,
            round(self.pressure_bar * 10),
            min(0xFFFF, round(remaining * 100)),
        )

    def stop(self, ecu: EcuDiagnostics) -> None:
        """Release at once (a running test becomes stopped)."""
        if self.state is TestState.RUNNING:
            ecu.stop_actuator_test()
            self.state = TestState.STOPPED

    def poll(self, ecu: EcuDiagnostics, now: float) -> None:
        """Follow a running test: completed at its end, aborted if the ECU ended it early."""
        if self.state is not TestState.RUNNING:
            return
        if now >= self.end_s:
            ecu.stop_actuator_test()
            self.state = TestState.COMPLETED
        elif not ecu.actuator_test_running():
            ended = now >= self.end_s - END_SLACK_S
            self.state = TestState.COMPLETED if ended else TestState.ABORTED
