"""Tire property files (``.tir``): the ASCII format of MF-Tyre, Adams and most tire tools.

A file is a sequence of ``[SECTION]`` headers and ``KEY = value`` lines; ``$`` starts a comment
anywhere outside a quoted string, lines starting with ``!`` are comments, and a ``$---`` line
separates sections. Values are numbers or quoted strings. Keys are case-insensitive (kept
upper case here). A malformed line, a duplicate key or a key outside any section raises
:class:`TirError` naming the file, the line and what was wrong.
"""

from __future__ import annotations

import re
import stat
from pathlib import Path

from espsim.dbc.errors import ParameterError
from espsim.dbc.limits import MAX_PARAMETER_FILE_BYTES

Value = float | str
Sections = dict[str, dict[str, Value]]

_SECTION = re.compile(r"^\[([A-Za-z0-9_]+)\]$")
_ASSIGNMENT = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)\s*=\s*(.+)$")


class TirError(ParameterError):
    """A tire property file is malformed or lacks (or misspells) a key the model needs."""


def _strip_comment(line: str) -> str:
    """``line`` without its ``$`` comment (a ``$`` inside quotes is kept)."""
    quoted = False
    for i, char in enumerate(line):
        if char == "'":
            quoted = not quoted
        elif char == "$" and not quoted:
            return line[:i]
    return line


def _value(text: str, file: str, section: str, key: str) -> Value:
    text = text.strip()
    if len(text) >= 2 and text[0] == text[-1] == "'":
        return text[1:-1]
    try:
        return float(text)
    except ValueError:
        problem = f"{text!r} is neither a number nor a 'string'"
        raise TirError(file, f"[{section}] {key}", problem) from None


def parse_tir(text: str, file: str = "<tir>") -> Sections:
    """Every section of a ``.tir`` text: ``{SECTION: {KEY: number or string}}``."""
    sections: Sections = {}
    current: str | None = None
    for number, raw in enumerate(text.splitlines(), start=1):
        stripped = raw.strip()
        if not stripped or stripped.startswith(("!", "$")):
            continue
        line = _strip_comment(stripped).strip()
        if not line:
            continue
        header = _SECTION.match(line)
        if header:
            current = header.group(1).upper()
            if current in sections:
                raise TirError(file, f"[{current}]", f"line {number}: the section appears twice")
            sections[current] = {}
            continue
        assignment = _ASSIGNMENT.match(line)
        if assignment is None:
            raise TirError(file, f"line {number}", f"not a [SECTION] or KEY = value: {line!r}")
        if current is None:
            raise TirError(file, f"line {number}", f"{line!r} comes before any [SECTION]")
        key = assignment.group(1).upper()
        if key in sections[current]:
            raise TirError(file, f"[{current}] {key}", f"line {number}: the key appears twice")
        sections[current][key] = _value(assignment.group(2), file, current, key)
    return sections


def read_tir(path: str | Path) -> Sections:
    """:func:`parse_tir` of a file; a missing or unreadable file names itself."""
    path = Path(path)
    try:
        info = path.stat()
        if not stat.S_ISREG(info.st_mode):  # a directory, a device or a pipe: never ends
            raise TirError(str(path), "", "not a regular file; give a .tir file")
        if info.st_size > MAX_PARAMETER_FILE_BYTES:
            raise TirError(str(path), "", f"larger than {MAX_PARAMETER_FILE_BYTES} bytes")
        text = path.read_text(encoding="latin-1")  # tire tools write Latin-1 comments
    except OSError as exc:
        raise TirError(str(path), "", f"cannot read: {exc.strerror or exc}") from None
    return parse_tir(text, str(path))
