"""Reading a bus log for ``espsim dump --file``: every problem with the file (missing, not a
regular file, an unknown format, truncated or garbage content) is one
:class:`~dbc.errors.ParameterError` naming the file and the frame where reading stopped."""

from __future__ import annotations

import stat
from collections.abc import Iterator
from pathlib import Path

import can
from can.io.player import MESSAGE_READERS

from espsim.dbc.errors import ParameterError

COMPRESSED = ".gz"
"""python-can reads ``NAME.log.gz`` (any text format, gzip-compressed) too."""


def log_format(path: Path) -> str:
    """The python-can format of ``path`` by its extension (``.log``, ``.asc``, ...)."""
    suffixes = path.suffixes[-2:] if path.suffix.lower() == COMPRESSED else path.suffixes[-1:]
    ext = suffixes[0].lower() if suffixes else ""
    if ext not in MESSAGE_READERS:
        known = ", ".join(sorted(MESSAGE_READERS))
        raise ParameterError(
            str(path), "", f"unknown log format {ext or '(no extension)'!r}; dump reads {known}"
        )
    return ext


def read_log(path: Path) -> Iterator[can.Message]:
    """The frames of the log at ``path``, in order; a file that cannot be read to its end
    raises ParameterError naming it and the frame (1-based) that did not read."""
    name = str(path)
    try:
        info = path.stat()
    except FileNotFoundError:
        raise ParameterError(name, "", "no such file") from None
    except OSError as exc:
        raise ParameterError(name, "", f"cannot read: {exc.strerror or exc}") from None
    if not stat.S_ISREG(info.st_mode):
        what = "a directory" if stat.S_ISDIR(info.st_mode) else "not a regular file"
        raise ParameterError(name, "", f"{what}; give a log file")
    kind = log_format(path)
    count = 0
    try:
        with can.LogReader(name) as reader:
            for msg in reader:
                count += 1
                yield msg
    except (ParameterError, GeneratorExit):
        raise
    except PermissionError:
        raise ParameterError(name, "", "cannot read: permission denied (check its mode)") from None
    except Exception as exc:  # every reader fails in its own way on a bad file
        raise ParameterError(name, "", bad_content(kind, count, exc)) from None


def bad_content(kind: str, count: int, exc: Exception) -> str:
    """Where and why a ``kind`` log stopped reading after ``count`` good frames."""
    if isinstance(exc, UnicodeDecodeError):
        why = f"binary data where {kind} is text (byte 0x{exc.object[exc.start]:02X})"
    else:
        why = f"{type(exc).__name__}: {exc}"
    where = f"at frame {count + 1}, after {count} good ones" if count else "at its start"
    return f"not a valid {kind} log {where} (truncated, or not a {kind} file?): {why}"
