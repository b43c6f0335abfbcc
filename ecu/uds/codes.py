"""UDS (ISO 14229-1) service identifiers, negative response codes and message helpers. Pure."""

from __future__ import annotations

# services
DIAGNOSTIC_SESSION_CONTROL = 0x10
ECU_RESET = 0x11
CLEAR_DIAGNOSTIC_INFORMATION = 0x14
READ_DTC_INFORMATION = 0x19
READ_DATA_BY_IDENTIFIER = 0x22
SECURITY_ACCESS = 0x27
WRITE_DATA_BY_IDENTIFIER = 0x2E
ROUTINE_CONTROL = 0x31
TESTER_PRESENT = 0x3E
CONTROL_DTC_SETTING = 0x85

POSITIVE_OFFSET = 0x40
NEGATIVE_RESPONSE = 0x7F
SUPPRESS_POSITIVE = 0x80
"""The suppressPosRspMsgIndicationBit of a sub-function byte."""

# negative response codes
GENERAL_REJECT = 0x10
SERVICE_NOT_SUPPORTED = 0x11
SUBFUNCTION_NOT_SUPPORTED = 0x12
INCORRECT_LENGTH = 0x13
RESPONSE_TOO_LONG = 0x14
BUSY_REPEAT_REQUEST = 0x21
CONDITIONS_NOT_CORRECT = 0x22
REQUEST_SEQUENCE_ERROR = 0x24
REQUEST_OUT_OF_RANGE = 0x31
SECURITY_ACCESS_DENIED = 0x33
INVALID_KEY = 0x35
EXCEEDED_NUMBER_OF_ATTEMPTS = 0x36
REQUIRED_TIME_DELAY_NOT_EXPIRED = 0x37
RESPONSE_PENDING = 0x78
SUBFUNCTION_NOT_SUPPORTED_IN_ACTIVE_SESSION = 0x7E
SERVICE_NOT_SUPPORTED_IN_ACTIVE_SESSION = 0x7F

FUNCTIONAL_SILENT = frozenset(
    {
        SERVICE_NOT_SUPPORTED,
        SUBFUNCTION_NOT_SUPPORTED,
        REQUEST_OUT_OF_RANGE,
        SUBFUNCTION_NOT_SUPPORTED_IN_ACTIVE_SESSION,
        SERVICE_NOT_SUPPORTED_IN_ACTIVE_SESSION,
    }
)
"""NRCs a server does not send to a functionally addressed request (ISO 14229-1 7.5)."""

# sessions
DEFAULT_SESSION = 0x01
PROGRAMMING_SESSION = 0x02
EXTENDED_SESSION = 0x03


class NrcError(Exception):
    """A service's negative response: raised inside the server, never out of it."""

    def __init__(self, code: int) -> None:
        super().__init__(f"NRC 0x{code:02X}")
        self.code = code


def negative(service: int, code: int) -> bytes:
    """The negative response 7F SID NRC."""
    return bytes((NEGATIVE_RESPONSE, service & 0xFF, code))


def positive(service: int, *parts: bytes | int) -> bytes:
    """The positive response SID+0x40 followed by ``parts`` (ints are single bytes)."""
    out = bytearray((service + POSITIVE_OFFSET,))
    for part in parts:
        if isinstance(part, int):
            out.append(part)
        else:
            out += part
    return bytes(out)


def check_length(request: bytes, length: int) -> None:
    """NRC 0x13 unless ``request`` is exactly ``length`` bytes."""
    if len(request) != length:
        raise NrcError(INCORRECT_LENGTH)
