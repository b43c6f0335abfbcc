"""Fuzzing the parameter-file loaders: vehicles (with their ``.tir`` tires), calibrations,
scenarios and ``.tir`` files alone.

Inputs: the packaged files with 1..3 mutations each (a value replaced by NaN, ±inf, 1e308,
a huge integer, a negative, zero, a string, a boolean, a list or a table; a key deleted; an
unknown key added; a table made a scalar), random TOML-ish text built from the real keys
and broken syntax, and random bytes in several encodings. Property: every file either loads
or raises espsim's :class:`EspsimError` (a one-line message naming the file), never another
exception. Keys that accept an absurd magnitude (1e9, 1e308, a huge integer) are collected
and printed: they are reported, not failed here (ranges are another part of the issue).
"""

from __future__ import annotations

import json
import math
import random
import re
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from fuzz_frames import FUZZ_SETTINGS
from fuzz_frames import seeds as seed_values
from hypothesis import given, settings

from espsim.dbc.errors import EspsimError, ParameterError
from espsim.ecu.calibration import CALIBRATION_DIR, load_calibration
from espsim.hil.scenarios.scenario import SCENARIO_DIR, load_scenario
from espsim.plant.tires.magic_formula import MagicFormula
from espsim.plant.vehicle import VEHICLE_DIR, load_vehicle

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

pytestmark = pytest.mark.fuzz

LOADERS: dict[str, tuple[Callable[[Path], object], list[Path]]] = {
    "vehicle": (load_vehicle, sorted(VEHICLE_DIR.glob("*.toml"))),
    "calibration": (load_calibration, sorted(CALIBRATION_DIR.glob("*.toml"))),
    "scenario": (load_scenario, sorted(SCENARIO_DIR.glob("*.toml"))),
    "tir": (MagicFormula.from_tir, sorted(VEHICLE_DIR.glob("*.tir"))),
}
ABSURD = (1e9, 1e308, -1e308, 10**30)
WRONG: tuple[Any, ...] = (
    math.nan, math.inf, -math.inf, *ABSURD, 1e-300, -1, 0, 0.0, 2**63 - 1,
    "text", "", True, False, [], [1.0, "a"], {}, {"x": 1},
)  # fmt: skip


# -- a small TOML writer (tomllib reads only) ---------------------------------------------------
def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return (
            "nan"
            if math.isnan(value)
            else ("inf" if value > 0 else "-inf")
            if math.isinf(value)
            else repr(value)
        )
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return "{" + ", ".join(f"{_key(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"


def _key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


def to_toml(data: dict[str, Any], prefix: str = "") -> str:
    scalars = [f"{_key(k)} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    text = "\n".join(scalars) + "\n"
    for k, v in data.items():
        if isinstance(v, dict):
            name = f"{prefix}.{_key(k)}" if prefix else _key(k)
            text += f"\n[{name}]\n" + to_toml(v, name)
    return text


# -- mutations ------------------------------------------------------------------------------
def _leaves(data: dict[str, Any], path: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    out = []
    for k, v in data.items():
        out.append((*path, k))
        if isinstance(v, dict):
            out.extend(_leaves(v, (*path, k)))
    return out


def mutate(data: dict[str, Any], rng: random.Random) -> list[tuple[str, Any]]:
    """1..3 changes to ``data`` in place; what was set where (dotted key, value)."""
    changes = []
    for _ in range(rng.randint(1, 3)):
        leaves = _leaves(data)
        if not leaves:
            break
        path = rng.choice(leaves)
        table = data
        for part in path[:-1]:
            table = table[part]
        pick = rng.random()
        key = ".".join(path)
        if pick < 0.75:
            value = rng.choice(WRONG)
            if rng.random() < 0.3 and isinstance(table[path[-1]], int | float):
                value = table[path[-1]] * rng.choice([-1, 1e3, 1e6, 1e-6])  # a plausible typo
            table[path[-1]] = value
            changes.append((key, value))
        elif pick < 0.9:
            del table[path[-1]]
            changes.append((key, "deleted"))
        else:
            table[f"{path[-1]}_typo"] = 1.0
            changes.append((key + "_typo", "added"))
    return changes


def random_toml(keys: list[str], rng: random.Random) -> bytes:
    """TOML-ish text from the real keys: headers, assignments, broken syntax, odd encodings."""
    values = ["nan", "inf", "-inf", "1e999", "1e308", "-0", "0x7FFFFFFFFFFFFFFFFF", "true",
              '"x"', "'", '"unterminated', "[1, 2", "{a = 1}", "1979-05-27", "1_000", "",
              "2 3", "[[", "=", "\\u0000"]  # fmt: skip
    lines = []
    for _ in range(rng.randint(0, 30)):
        pick = rng.random()
        key = rng.choice(keys)
        if pick < 0.2:
            lines.append(f"[{key}]")
        elif pick < 0.8:
            value = rng.choice(values) if rng.random() < 0.7 else repr(rng.uniform(-1e6, 1e6))
            lines.append(f"{key} = {value}")
        else:
            lines.append(rng.randbytes(rng.randint(0, 20)).decode("latin-1"))
    text = "\n".join(lines)
    encoding = rng.choice(["utf-8", "utf-8", "latin-1", "utf-16", "utf-32"])
    return text.encode(encoding, errors="replace")


# -- the property ---------------------------------------------------------------------------
TALLY: dict[str, int] = {}
ACCEPTED_ABSURD: dict[str, set[str]] = {}


def _load(what: str, path: Path, changes: list[tuple[str, Any]]) -> None:
    loader = LOADERS[what][0]
    try:
        loader(path)
    except EspsimError as exc:
        message = str(exc)
        assert "\n" not in message.strip() or what == "tir", message
        TALLY[f"{what} rejected"] = TALLY.get(f"{what} rejected", 0) + 1
        return
    TALLY[f"{what} loaded"] = TALLY.get(f"{what} loaded", 0) + 1
    for key, value in changes:
        if isinstance(value, int | float) and not isinstance(value, bool) and abs(value) >= 1e9:
            ACCEPTED_ABSURD.setdefault(what, set()).add(key)


def _tir_mutated(text: str, rng: random.Random) -> str:
    lines = text.splitlines()
    for _ in range(rng.randint(1, 4)):
        i = rng.randrange(len(lines))
        if "=" in lines[i] and rng.random() < 0.8:
            key = lines[i].split("=")[0]
            word = rng.choice(["nan", "inf", "1e308", "-1e308", "0", "'x'", "", "1e999", "'"])
            lines[i] = f"{key}= {word}"
        elif rng.random() < 0.5:
            del lines[i]
        else:
            lines.insert(i, rng.choice(["[MODEL]", "KEY = 1", "= 3", "[bad section", "\x00"]))
    return "\n".join(lines)


def _one_example(seed: int, folder: Path) -> None:
    rng = random.Random(seed)
    for what, (_, sources) in LOADERS.items():
        source = rng.choice(sources)
        suffix = source.suffix
        path = folder / f"fuzz-{what}{suffix}"
        if what == "tir":
            path.write_text(_tir_mutated(source.read_text("latin-1"), rng), "latin-1")
            _load(what, path, [])
            path.write_bytes(rng.randbytes(rng.randint(0, 400)))
            _load(what, path, [])
            continue
        data = tomllib.loads(source.read_text())
        keys = [leaf[-1] for leaf in _leaves(data)]
        changes = mutate(data, rng)
        path.write_text(to_toml(data))
        _load(what, path, changes)
        path.write_bytes(random_toml(keys, rng))
        _load(what, path, [])
        path.write_bytes(rng.randbytes(rng.randint(0, 200)))
        _load(what, path, [])


def test_parameter_files_load_or_fail_with_an_espsim_error(tmp_path: Path) -> None:
    @settings(FUZZ_SETTINGS, max_examples=FUZZ_SETTINGS.max_examples // 2)
    @given(seed=seed_values)
    def run(seed: int) -> None:
        _one_example(seed, tmp_path)

    start = time.perf_counter()
    run()
    wall = time.perf_counter() - start
    files = sum(TALLY.values())
    print(f"\nfuzz parameter files: {files} files in {wall:.1f} s: {dict(sorted(TALLY.items()))}")
    for what, keys in sorted(ACCEPTED_ABSURD.items()):
        print(f"  {what}: accepted a magnitude >= 1e9 for {', '.join(sorted(keys))}")
    assert files >= FUZZ_SETTINGS.max_examples // 2 * 10
    for what in LOADERS:
        assert TALLY.get(f"{what} rejected", 0) > 0, what


def test_every_numeric_key_set_absurd_loads_or_fails_with_an_espsim_error(tmp_path: Path) -> None:
    """Each number of each packaged vehicle, calibration and scenario set alone to 1e9 and
    to 1e308: the file loads or raises EspsimError. The keys that load are printed (the
    unbounded keys of this report)."""
    accepted: dict[str, list[str]] = {}
    tried = 0
    sources = [
        ("vehicle", VEHICLE_DIR / "article.toml"),
        ("calibration", CALIBRATION_DIR / "article.toml"),
        *(("scenario", path) for path in LOADERS["scenario"][1]),
    ]
    for what, source in sources:
        original = tomllib.loads(source.read_text())
        for leaf in _leaves(original):
            for value in (1e9, 1e308):
                data = tomllib.loads(source.read_text())
                table = data
                for part in leaf[:-1]:
                    table = table[part]
                if isinstance(table[leaf[-1]], bool) or not isinstance(
                    table[leaf[-1]], int | float
                ):
                    continue
                table[leaf[-1]] = value
                path = tmp_path / source.name
                path.write_text(to_toml(data))
                tried += 1
                try:
                    LOADERS[what][0](path)
                except EspsimError:
                    continue
                accepted.setdefault(f"{what} {source.stem} = {value:g}", []).append(".".join(leaf))
    print(f"\n{tried} absurd values tried; accepted:")
    for where, keys in sorted(accepted.items()):
        print(f"  {where}: {len(keys)} keys: {', '.join(keys)}")
    assert tried > 100


# -- regressions: what the fuzzing found -------------------------------------------------------
@pytest.mark.parametrize(
    "content",
    [
        b"\xff\xfe\x00\x01binary",
        "# caf\xe9".encode("latin-1"),
        "a = 1".encode("utf-16"),
    ],
    ids=["binary", "latin-1", "utf-16"],
)
@pytest.mark.parametrize("what", ["vehicle", "calibration", "scenario"])
def test_a_parameter_file_that_is_not_utf8_is_a_parameter_error(
    tmp_path: Path, what: str, content: bytes
) -> None:
    """Found: tomllib's UnicodeDecodeError came out of every TOML loader (a traceback)."""
    path = tmp_path / f"{what}.toml"
    path.write_bytes(content)
    with pytest.raises(ParameterError) as error:
        LOADERS[what][0](path)
    assert str(path) in str(error.value)


def test_a_parameter_file_that_is_a_directory_is_a_parameter_error(tmp_path: Path) -> None:
    """Found with the above: IsADirectoryError came out of the loaders."""
    folder = tmp_path / "vehicle.toml"
    folder.mkdir()
    with pytest.raises(ParameterError) as error:
        load_vehicle(folder)
    assert str(folder) in str(error.value)


@pytest.mark.parametrize("kind", ["[]", "{}", "[1, 2]"])
def test_a_scenario_whose_maneuver_is_a_list_or_table_is_a_parameter_error(
    tmp_path: Path, kind: str
) -> None:
    """Found: ``maneuver = []`` gave TypeError (unhashable type: 'list') in load_scenario."""
    path = tmp_path / "odd.toml"
    path.write_text(f"maneuver = {kind}\n")
    with pytest.raises(ParameterError, match="maneuver"):
        load_scenario(path)
