"""The campaign file: a matrix of run parameters in TOML, expanded into runs.

::

    [campaign]
    name = "mu-sweep"        # the results folder is campaign-<name>/ (default: the file's stem)
    seed = 1                 # each run's noise seed is derived from it and the run's parameters
    plot = ["amplitude_a", "mu"]        # heatmap axes (optional; --plot X Y)

    [base]                   # one value each, the same for every run
    scenario = "sine-with-dwell"

    [matrix]                 # a list each: every combination is a run
    amplitude_a = [2.0, 4.0, 6.5]
    mu = [0.3, 0.7, 1.0]
    esp = [false, true]
    fault = ["none", "yaw-offset"]

    [faults.yaw-offset]      # a fault of the vocabulary (espsim.hil.testing.faults), by name
    kind = "offset"
    message = "IMU_YawRateAccel"
    signal = "IMU_YawRate"
    offset = 5.0
    start_s = 0.5

    [[exclude]]              # combinations left out: every key matches (a list: any of them)
    mu = 0.3
    amplitude_a = [4.0, 6.5]

A parameter is a run key (:data:`RUN_KEYS`), a scenario header key (:data:`HEADER_KEYS`) or a
field of the scenario's manoeuvre table as the scenario files name it (``amplitude_a``).
``seed`` in ``[base]`` or ``[matrix]`` gives the noise seed itself instead of a derived one.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from espsim.dbc.errors import ParameterError

RUN_KEYS = ("scenario", "vehicle", "calibration", "ecu", "mu", "seed", "esp", "fault")
"""The parameters of a run that are not the scenario's own."""
HEADER_KEYS = ("initial_speed_kph", "duration_s", "grade_pct", "bank_deg")
"""The scenario header's keys a campaign may set (``mu`` is a run key)."""
DEFAULTS: dict[str, object] = {"scenario": "sine-with-dwell", "vehicle": "sedan", "esp": True}
"""What a run has when the campaign does not say."""
NO_FAULT = "none"
"""The ``fault`` value of a run without a fault."""
MAX_RUNS = 100_000
"""The most runs one campaign file may expand to (before filters)."""
SEED_LIMIT = 2**32
"""Seeds are in [0, 2**32) (numpy's range)."""

Scalar = str | int | float | bool


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: picklable, self-contained (it travels to a worker as it is)."""

    run_id: str
    """A short hash of the run's parameters and seed: the same run in any later expansion."""
    index: int
    """Its place in the expanded (and filtered) run list, from 0."""
    seed: int
    """The sensor noise seed."""
    params: dict[str, object]
    """Every parameter of the run by name (JSON scalars and strings)."""
    fault_spec: str = ""
    """The fault's definition as canonical JSON (``""``: none)."""


@dataclass(frozen=True)
class Campaign:
    """A campaign file, loaded and checked."""

    name: str
    path: Path | None
    seed: int = 0
    base: dict[str, object] = field(default_factory=dict)
    matrix: tuple[tuple[str, tuple[object, ...]], ...] = ()
    exclude: tuple[dict[str, tuple[object, ...]], ...] = ()
    faults: dict[str, dict[str, object]] = field(default_factory=dict)
    plot: tuple[str, str] | None = None
    description: str = ""

    def runs(self) -> list[RunSpec]:
        """Every combination of the matrix over the base, without the excluded ones."""
        keys = [key for key, _ in self.matrix]
        out: list[RunSpec] = []
        for values in itertools.product(*(vals for _, vals in self.matrix)):
            params = {**DEFAULTS, **self.base, **dict(zip(keys, values, strict=True))}
            if any(_matches(rule, params) for rule in self.exclude):
                continue
            out.append(make_run(len(out), params, self.seed, self.faults))
        return out


def _matches(rule: Mapping[str, tuple[object, ...]], params: Mapping[str, object]) -> bool:
    return all(_same_in(params.get(key), values) for key, values in rule.items())


def _same_in(value: object, values: tuple[object, ...]) -> bool:
    """``value`` is one of ``values`` (1 and 1.0 alike, True never equal to 1)."""
    return any((type(v) is bool) == (type(value) is bool) and v == value for v in values)


def canonical(data: object) -> str:
    """JSON with sorted keys and no spaces: the same text on every machine."""
    return json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)


def derived_seed(campaign_seed: int, params: Mapping[str, object]) -> int:
    """A noise seed from the campaign's seed and the run's parameters (SHA-256, not
    Python's salted ``hash``: the same on every process and machine)."""
    digest = hashlib.sha256(f"{campaign_seed}:{canonical(dict(params))}".encode()).digest()
    return int.from_bytes(digest[:4], "big")


def make_run(
    index: int,
    params: Mapping[str, object],
    campaign_seed: int = 0,
    faults: Mapping[str, Mapping[str, object]] | None = None,
) -> RunSpec:
    """The run with ``params``: its seed (``params["seed"]`` if given, else derived) and id."""
    params = dict(params)
    given = params.get("seed")
    seed = int(given) if isinstance(given, int) else derived_seed(campaign_seed, params)
    fault_name = params.get("fault", NO_FAULT)
    spec = ""
    if fault_name != NO_FAULT and faults is not None and isinstance(fault_name, str):
        spec = canonical(dict(faults[fault_name]))
    run_id = hashlib.sha256(canonical({"p": params, "s": seed, "f": spec}).encode()).hexdigest()
    return RunSpec(run_id[:12], index, seed, params, spec)


# -- the file -----------------------------------------------------------------------------
def load_campaign(path: Path) -> Campaign:
    """The campaign in TOML file ``path``; every key and value checked (ParameterError naming
    the file, the key and the value)."""
    from espsim.dbc.paramfile import read_toml

    path = Path(path)
    file = str(path)
    data = dict(read_toml(path))
    known = {"campaign", "base", "matrix", "faults", "exclude"}
    for key in data:
        if key not in known:
            raise ParameterError(file, key, f"unknown section; sections: {', '.join(known)}")
    head = _table(data, "campaign", file)
    for key in head:
        if key not in ("name", "seed", "plot", "description"):
            raise ParameterError(file, f"campaign.{key}", "unknown key (name, seed, plot, ...)")
    name = head.get("name", path.stem)
    if not isinstance(name, str) or not name or "/" in name or name.startswith("."):
        raise ParameterError(file, "campaign.name", f"{name!r} is not a folder-safe name")
    seed = head.get("seed", 0)
    if type(seed) is not int or not 0 <= seed < SEED_LIMIT:
        raise ParameterError(
            file, "campaign.seed", f"{seed!r} is not an integer 0–{SEED_LIMIT - 1}"
        )
    description = head.get("description", "")
    if not isinstance(description, str):
        raise ParameterError(file, "campaign.description", f"{description!r} is not text")
    faults = _faults(_table(data, "faults", file), file)
    from espsim.hil.campaign.checks import located

    base = {
        key: located(_scalar(file, f"base.{key}", v), key, path)
        for key, v in _table(data, "base", file).items()
    }
    matrix = []
    for key, values in _table(data, "matrix", file).items():
        if key in base:
            raise ParameterError(file, f"matrix.{key}", "also in [base]: give it in one of them")
        if not isinstance(values, list) or not values:
            raise ParameterError(file, f"matrix.{key}", f"{values!r} is not a non-empty list")
        checked = tuple(located(_scalar(file, f"matrix.{key}", v), key, path) for v in values)
        if len(set(map(canonical, checked))) < len(checked):
            raise ParameterError(file, f"matrix.{key}", f"{values!r} repeats a value")
        matrix.append((key, checked))
    total = math.prod(len(v) for _, v in matrix)
    if total > MAX_RUNS:
        raise ParameterError(file, "matrix", f"{total} combinations: at most {MAX_RUNS}")
    campaign = Campaign(
        name,
        path,
        seed,
        base,
        tuple(matrix),
        _excludes(data.get("exclude", []), file),
        faults,
        None,
        description,
    )
    check_parameters(campaign, file)
    plot = head.get("plot")
    if plot is not None:
        names = {k for k, _ in matrix} | set(base)
        if not (isinstance(plot, list) and len(plot) == 2 and all(p in names for p in plot)):
            raise ParameterError(
                file, "campaign.plot", f"{plot!r} is not two parameters of the campaign"
            )
        campaign = dataclasses.replace(campaign, plot=(str(plot[0]), str(plot[1])))
    return campaign


def _table(data: Mapping[str, Any], key: str, file: str) -> dict[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ParameterError(file, key, f"{value!r} is not a table")
    return value


def _scalar(file: str, key: str, value: object) -> object:
    if isinstance(value, float) and not math.isfinite(value):
        raise ParameterError(file, key, f"{value!r} is not a finite number")
    if not isinstance(value, (str, int, float, bool)):
        raise ParameterError(file, key, f"{value!r} is not a number, text or true/false")
    return value


def _faults(table: dict[str, Any], file: str) -> dict[str, dict[str, object]]:
    from espsim.hil.testing.faults import make_fault

    out: dict[str, dict[str, object]] = {}
    for name, spec in table.items():
        key = f"faults.{name}"
        if name == NO_FAULT:
            raise ParameterError(file, key, f"{NO_FAULT!r} means no fault: name it otherwise")
        if not isinstance(spec, dict) or not isinstance(spec.get("kind"), str):
            raise ParameterError(file, key, f"{spec!r} is not a table with a kind")
        fields = {k: v for k, v in spec.items() if k != "kind"}
        try:
            make_fault(spec["kind"], **fields)
        except ValueError as exc:  # FaultError: the kind or a field
            raise ParameterError(file, key, str(exc)) from None
        out[name] = dict(spec)
    return out


def _excludes(rules: object, file: str) -> tuple[dict[str, tuple[object, ...]], ...]:
    if not isinstance(rules, list):
        raise ParameterError(file, "exclude", f"{rules!r} is not an array of tables [[exclude]]")
    out = []
    for i, rule in enumerate(rules):
        if not isinstance(rule, dict) or not rule:
            raise ParameterError(file, f"exclude[{i}]", f"{rule!r} is not a non-empty table")
        out.append(
            {
                k: tuple(_scalar(file, f"exclude[{i}].{k}", x) for x in v)
                if isinstance(v, list)
                else (_scalar(file, f"exclude[{i}].{k}", v),)
                for k, v in rule.items()
            }
        )
    return tuple(out)


def check_parameters(campaign: Campaign, file: str) -> None:
    """Every parameter name known and every value of the right kind; the names (scenario,
    vehicle, calibration, ECU, fault) resolve. ParameterError naming the key and value."""
    from espsim.hil.campaign import checks

    values: dict[str, tuple[tuple[str, object], ...]] = {}
    for key, value in campaign.base.items():
        values[key] = ((f"base.{key}", value),)
    for key, vals in campaign.matrix:
        values[key] = tuple((f"matrix.{key}", v) for v in vals)
    scenarios = [v for _, v in values.get("scenario", (("", DEFAULTS["scenario"]),))]
    fields = checks.maneuver_fields(file, [str(s) for s in scenarios], campaign.path)
    for key, entries in values.items():
        for where, value in entries:
            if key in RUN_KEYS:
                checks.run_value(file, where, key, value, campaign.faults, campaign.path)
            elif key in HEADER_KEYS:
                checks.number(file, where, value)
            elif key not in fields:
                raise ParameterError(
                    file,
                    where,
                    "not a parameter: "
                    f"{', '.join(RUN_KEYS + HEADER_KEYS)} or a field of the scenario "
                    f"({', '.join(sorted(fields)) or 'none'})",
                )
    for i, rule in enumerate(campaign.exclude):
        for key in rule:
            if key not in values and key not in DEFAULTS:
                raise ParameterError(
                    file, f"exclude[{i}].{key}", "not a parameter of this campaign"
                )
