"""One run of a campaign, as a worker runs it: the lockstep run and its row of results."""

from __future__ import annotations

import math
import os
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from espsim.dbc.errors import ParameterError

if TYPE_CHECKING:
    from espsim.hil.campaign.spec import RunSpec
    from espsim.hil.loop.run import RunConfig

EXCLUSIVE = {"amplitude_a": "amplitude_deg", "amplitude_deg": "amplitude_a"}
"""Manoeuvre fields of which a scenario gives one: setting one drops the other."""
LOCKSTEP_BUS = "virtual"
"""The in-process bus of a campaign's runs: python-can's, as ``espsim series`` always ran."""


def execute_run(
    run: RunSpec, *, config: Callable[[RunSpec], RunConfig] | None = None
) -> dict[str, object]:
    """The row of ``run``: its id, index, seed, parameters, verdict, error text ("" if none),
    wall time (s), worker (host:pid) and every metric as ``m.<name>``. Never raises for a
    run that fails: its row has ``error`` = "ExcType: message" (a KeyboardInterrupt still
    ends the caller). ``config``: how the run's lockstep configuration is made (default
    :func:`run_config`, from the parameters)."""
    from espsim.hil.loop.run import run_lockstep
    from espsim.hil.report.metrics import metrics

    row: dict[str, object] = {"run_id": run.run_id, "index": run.index, "seed": run.seed}
    row.update(run.params)
    row.update(verdict=None, error="")
    start = time.perf_counter()
    try:
        cfg = (config or run_config)(run)
        report: Any = metrics(cfg, run_lockstep(cfg))
    except Exception as exc:  # the run's failure is its result: recorded, never lost
        row["error"] = " ".join(f"{type(exc).__name__}: {exc}".split())
    else:
        row["verdict"] = report["verdict"]
        for name, value in report["metrics"].items():
            row[f"m.{name}"] = _number(value)
    row["wall_s"] = time.perf_counter() - start
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return row


def _number(value: object) -> object:
    """A metric as a cell: a float, true/false or text as it is; infinite or missing: None."""
    if isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, float)) and math.isfinite(value):
        return float(value)
    return None


def run_config(run: RunSpec) -> RunConfig:
    """The lockstep run of ``run``'s parameters (the scenario with its fields overridden)."""
    from espsim.hil.loop.rig import resolve
    from espsim.hil.loop.run import RunConfig

    p = run.params
    setup = resolve(
        scenario_of(p),
        str(p.get("vehicle", "sedan")),
        _text(p.get("calibration")),
        mu=_float(p.get("mu")),
        esp=bool(p.get("esp", True)),
        seed=run.seed,
        ecu=str(p.get("ecu", "espsim")),
    )
    return RunConfig(
        setup.scenario,
        setup.vehicle,
        setup.calibration,
        esp=setup.esp,
        seed=setup.seed,
        ecu=setup.ecu,
        bus=LOCKSTEP_BUS,
        faults=_faults(run.fault_spec),
    )


def scenario_of(params: dict[str, object]) -> Any:
    """The scenario named by ``params["scenario"]`` with the header keys and manoeuvre fields
    of ``params`` put into its tables, checked as a scenario file is."""
    import dataclasses

    from espsim.dbc.paramfile import read_toml, resolve
    from espsim.hil.campaign.spec import HEADER_KEYS, RUN_KEYS
    from espsim.hil.scenarios.scenario import MANEUVERS, SCENARIO_DIR, scenario_from_data

    path = resolve(str(params.get("scenario", "sine-with-dwell")), SCENARIO_DIR, "scenario")
    data = dict(read_toml(path))
    kind = data.get("maneuver")
    table = dict(data.get(kind, {})) if isinstance(kind, str) else {}
    fields = (
        {f.name for f in dataclasses.fields(MANEUVERS[kind].params)} if kind in MANEUVERS else set()
    )
    for key, value in params.items():
        if key in RUN_KEYS:
            continue
        if key in HEADER_KEYS:
            data[key] = value
        elif key in fields:
            table.pop(EXCLUSIVE.get(key, ""), None)
            table[key] = value
        else:
            raise ParameterError(str(path), key, f"not a parameter of a {kind} scenario")
    if isinstance(kind, str):
        data[kind] = table
    return scenario_from_data(data, Path(path))


def _faults(spec: str) -> tuple[Any, ...]:
    if not spec:
        return ()
    import json

    from espsim.hil.testing.faults import make_fault

    fields = dict(json.loads(spec))
    return (make_fault(str(fields.pop("kind")), **fields),)


def _text(value: object) -> str | None:
    return None if value is None else str(value)


def _float(value: object) -> float | None:
    return None if value is None else float(value)  # type: ignore[arg-type]
