"""Parameter files: TOML sections read into frozen dataclasses, strictly.

Shared by every room (plant vehicles, ECU calibrations, scenarios), so it sits with the other
shared contract, the network.

Every field of a parameter dataclass is a key, required unless it has a default; its
``metadata["check"]`` (see :func:`param`) rejects impossible values. Unknown keys, missing
keys, wrong types and impossible values raise :class:`~dbc.errors.ParameterError` naming the
file, the dotted key and the value.
"""

from __future__ import annotations

import dataclasses
import math
import os
import stat
import sys
import types
import typing
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

from espsim.dbc.errors import ParameterError
from espsim.dbc.limits import MAX_PARAMETER_FILE_BYTES, MAX_PARAMETER_MAGNITUDE

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

T = TypeVar("T")
Check = Callable[[Any], "str | None"]


_REQUIRED: Any = dataclasses.MISSING


def number_or_text(text: str) -> int | float | str:
    """``text`` as a whole number, else a number, else itself (a fault field, a CSV cell)."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def param(
    check: Check | None = None, unit: str = "", doc: str = "", default: Any = _REQUIRED
) -> Any:
    """A dataclass field with a value check, a unit and a description; required unless it
    has a ``default``."""
    return dataclasses.field(default=default, metadata={"check": check, "unit": unit, "doc": doc})


def positive(value: float) -> str | None:
    return None if value > 0 else "must be > 0"


def non_negative(value: float) -> str | None:
    return None if value >= 0 else "must be >= 0"


def between(low: float, high: float) -> Check:
    """Closed interval [low, high]."""

    def check(value: float) -> str | None:
        return None if low <= value <= high else f"must be in [{low:g}, {high:g}]"

    return check


def above_below(low: float, high: float) -> Check:
    """Open interval (low, high)."""

    def check(value: float) -> str | None:
        return None if low < value < high else f"must be in ({low:g}, {high:g})"

    return check


def one_of(*choices: str) -> Check:
    def check(value: str) -> str | None:
        return None if value in choices else f"must be one of {', '.join(choices)}"

    return check


def packaged(directory: Path) -> list[str]:
    """Names of the TOML files in a package directory."""
    return sorted(p.stem for p in directory.glob("*.toml"))


def resolve(name_or_path: str | Path, directory: Path, what: str) -> Path:
    """The file behind a packaged name (``article``) or a path to a TOML file."""
    text = str(name_or_path)
    if text in packaged(directory):
        return directory / f"{text}.toml"
    path = Path(text)
    if path.suffix == ".toml" or path.exists():
        return path
    raise ParameterError(text, "", f"no such {what}; packaged: {', '.join(packaged(directory))}")


def regular_file(
    path: Path, kind: str, error: type[ParameterError] = ParameterError
) -> os.stat_result:
    """``path``'s stat when it is a regular file; else ``error`` naming it (missing, not
    readable, a directory, a device or a pipe: reading one of those may never end), with
    ``kind`` (e.g. "a TOML file") saying what to give instead."""
    name = str(path)
    try:
        info = path.stat()
    except FileNotFoundError:
        raise error(name, "", "no such file") from None
    except OSError as exc:
        raise error(name, "", f"cannot read: {exc.strerror or exc}") from None
    if stat.S_ISDIR(info.st_mode):
        raise error(name, "", f"is a directory; give {kind}")
    if not stat.S_ISREG(info.st_mode):
        raise error(name, "", f"not a regular file (a device or a pipe); give {kind}")
    return info


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file. Whatever is wrong with it (missing, a directory, a device or pipe,
    unreadable, larger than :data:`~dbc.limits.MAX_PARAMETER_FILE_BYTES`, not UTF-8, not
    TOML) raises ParameterError naming the file and what to do."""
    file = Path(path)
    name = str(file)
    info = regular_file(file, "a TOML file")
    limit = MAX_PARAMETER_FILE_BYTES
    if info.st_size > limit:
        raise ParameterError(
            name, "", f"{info.st_size} bytes: larger than a parameter file may be ({limit} bytes)"
        )
    try:
        with file.open("rb") as handle:
            raw = handle.read(limit + 1)
    except PermissionError:
        raise ParameterError(name, "", "cannot read: permission denied (check its mode)") from None
    except OSError as exc:
        raise ParameterError(name, "", f"cannot read: {exc.strerror or exc}") from None
    if len(raw) > limit:  # it grew after stat
        raise ParameterError(name, "", f"larger than a parameter file may be ({limit} bytes)")
    return parse_toml(raw, name)


def parse_toml(raw: bytes, name: str) -> dict[str, Any]:
    """The TOML document in ``raw`` (UTF-8, an optional BOM); ParameterError naming ``name``
    and the offset or line of the first problem."""
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise ParameterError(name, "", "is UTF-16 text; TOML files are UTF-8: save it as UTF-8")
    if b"\0" in raw:
        at = raw.index(b"\0")
        raise ParameterError(name, "", f"binary data (a NUL byte at offset {at}), not TOML text")
    try:
        text = raw.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise ParameterError(
            name,
            "",
            f"not UTF-8 text (byte 0x{raw[exc.start]:02X} on line {line}, offset {exc.start}; "
            "Latin-1 or another encoding?): TOML files are UTF-8, save it as UTF-8",
        ) from None
    try:
        data: dict[str, Any] = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(name, "", f"not valid TOML: {exc}") from None
    except RecursionError:
        raise ParameterError(name, "", "not valid TOML: nested too deeply") from None
    return data


FILE_KEY = "file_key"
"""Field metadata: the key of the field in the file when it differs from the field's name."""


def build(
    cls: type[T],
    data: Mapping[str, Any],
    file: str,
    prefix: str = "",
    given: Mapping[str, Any] | None = None,
) -> T:
    """Build dataclass ``cls`` from ``data``: every field required, no other key allowed.

    ``given`` supplies fields that do not come from the file (a name, say); a field's
    ``FILE_KEY`` metadata names its key in the file when that differs from the field name.
    """
    if not isinstance(data, Mapping):
        raise ParameterError(file, prefix, f"expected a table, got {data!r}")
    given = dict(given or {})
    hints = typing.get_type_hints(cls)
    fields = {
        f.metadata.get(FILE_KEY, f.name): f
        for f in dataclasses.fields(cls)  # type: ignore[arg-type]
        if f.name not in given
    }
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = _key(prefix, unknown[0])
        raise ParameterError(
            file, where, f"unknown key (value {data[unknown[0]]!r}); allowed: {', '.join(fields)}"
        )
    missing = [
        name
        for name, fld in fields.items()
        if name not in data
        and fld.default is dataclasses.MISSING
        and fld.default_factory is dataclasses.MISSING
    ]
    if missing:
        raise ParameterError(file, _key(prefix, missing[0]), "missing key")
    values: dict[str, Any] = given
    for name, fld in fields.items():
        if name not in data:
            continue  # optional: its default applies
        key = _key(prefix, name)
        values[fld.name] = _value(hints[fld.name], data[name], file, key, fld.metadata.get("check"))
    return cls(**values)


def _value(hint: Any, raw: Any, file: str, key: str, check: Check | None) -> Any:
    origin = typing.get_origin(hint)
    if origin in (types.UnionType, typing.Union):
        options = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(options) != 1:  # pragma: no cover - a programming error
            raise TypeError(f"unsupported parameter type {hint!r} for {key}")
        hint = options[0]
    if dataclasses.is_dataclass(hint):
        return build(typing.cast(type, hint), raw, file, key)
    origin = typing.get_origin(hint)
    if origin is typing.Literal:
        choices = typing.get_args(hint)
        if raw not in choices:
            allowed = ", ".join(repr(c) for c in choices)
            raise ParameterError(file, key, f"{raw!r} is not one of {allowed}")
        value: Any = raw
    elif origin is tuple:  # tuple[float, ...]: a TOML array of numbers, at least one
        if not isinstance(raw, list) or not raw:
            raise ParameterError(file, key, f"{raw!r} is not a list of numbers")
        item = typing.get_args(hint)[0]
        value = tuple(_value(item, x, file, f"{key}[{i}]", None) for i, x in enumerate(raw))
    elif hint is float:
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            raise ParameterError(file, key, f"{raw!r} is not a number")
        value = float(raw)
        if not math.isfinite(value):
            raise ParameterError(file, key, f"{raw!r} is not finite")
    elif hint is int:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise ParameterError(file, key, f"{raw!r} is not an integer")
        value = raw
    elif hint is str:
        if not isinstance(raw, str):
            raise ParameterError(file, key, f"{raw!r} is not a string")
        value = raw
    elif hint is bool:
        if not isinstance(raw, bool):
            raise ParameterError(file, key, f"{raw!r} is not true or false")
        value = raw
    else:  # pragma: no cover - a programming error in a parameter dataclass
        raise TypeError(f"unsupported parameter type {hint!r} for {key}")
    if check is not None:
        problem = check(value)
        if problem:
            raise ParameterError(file, key, f"{value!r} {problem}")
    if hint in (float, int):  # the key's own range first: it says more
        _within_magnitude(value, file, key)
    return value


def _within_magnitude(value: float, file: str, key: str) -> None:
    if abs(value) > MAX_PARAMETER_MAGNITUDE:
        raise ParameterError(
            file,
            key,
            f"{value!r} is beyond ±{MAX_PARAMETER_MAGNITUDE:g}, the largest magnitude a "
            "parameter may have",
        )


def _key(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name
