"""Reading a bus log for ``espsim dump --file``: every problem with the file (missing, not a
regular file, an unknown format, truncated or garbage content, a row that is not a CAN frame)
is one :class:`LogFileError` naming the file and the frame where reading stopped."""

from __future__ import annotations

import numbers
from collections.abc import Iterator
from pathlib import Path

import can
from can.io.player import MESSAGE_READERS

from espsim.dbc.errors import LogFileError
from espsim.dbc.paramfile import regular_file

__all__ = ["LogFileError", "log_format", "read_log"]


MAX_FRAME_BYTES = 64
"""A CAN FD frame's most data bytes: a logged frame with more is not a frame."""

COMPRESSED = ".gz"
"""python-can reads ``NAME.log.gz`` (any text format, gzip-compressed) too."""


def log_format(path: Path) -> str:
    """The python-can format of ``path`` by its extension (``.log``, ``.asc``, ...)."""
    suffixes = path.suffixes[-2:] if path.suffix.lower() == COMPRESSED else path.suffixes[-1:]
    ext = suffixes[0].lower() if suffixes else ""
    if ext not in MESSAGE_READERS:
        known = ", ".join(sorted(MESSAGE_READERS))
        raise LogFileError(
            str(path), "", f"unknown log format {ext or '(no extension)'!r}; dump reads {known}"
        )
    return ext


def read_log(path: Path) -> Iterator[can.Message]:
    """The frames of the log at ``path``, in order; a file that cannot be read to its end
    raises ParameterError naming it and the frame (1-based) that did not read."""
    name = str(path)
    regular_file(path, "a log file", LogFileError)
    kind = log_format(path)
    count = 0
    try:
        with can.LogReader(name) as reader:
            for msg in reader:
                problem = not_a_frame(msg)
                if problem:
                    raise LogFileError(name, "", f"frame {count + 1}: {problem}")
                count += 1
                yield msg
    except (LogFileError, GeneratorExit):
        raise
    except PermissionError:
        raise LogFileError(name, "", "cannot read: permission denied (check its mode)") from None
    except Exception as exc:  # every reader fails in its own way on a bad file
        raise LogFileError(name, "", bad_content(kind, count, exc)) from None


def bad_content(kind: str, count: int, exc: Exception) -> str:
    """Where and why a ``kind`` log stopped reading after ``count`` good frames."""
    if isinstance(exc, UnicodeDecodeError):
        why = f"binary data where {kind} is text (byte 0x{exc.object[exc.start]:02X})"
    else:
        why = f"{type(exc).__name__}: {exc}"
    where = f"at frame {count + 1}, after {count} good ones" if count else "at its start"
    return f"not a valid {kind} log {where} (truncated, or not a {kind} file?): {why}"


def not_a_frame(msg: can.Message) -> str | None:
    """Why a logged row is not a CAN frame, or None (python-can's SQLite reader returns rows
    of any type: NULL, text)."""
    ident: object = msg.arbitration_id  # typed as python-can types them; may be anything
    data: object = msg.data
    stamp: object = msg.timestamp
    if not isinstance(ident, numbers.Integral) or not 0 <= int(ident) <= 0x1FFFFFFF:
        return f"identifier {ident!r} is not a CAN identifier"
    if not isinstance(data, bytes | bytearray) or len(data) > MAX_FRAME_BYTES:
        return f"data {data!r:.40} is not 0..{MAX_FRAME_BYTES} bytes"
    if not isinstance(stamp, numbers.Real):
        return f"timestamp {stamp!r:.40} is not a number"
    return None
