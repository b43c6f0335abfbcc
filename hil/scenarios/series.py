"""The FMVSS 126 sine-with-dwell series (S7.9): every amplitude, both directions, ESP off
and on, in lockstep; its table is ``espsim series``."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING, TypedDict

from espsim.dbc.errors import EspsimError, ParameterError
from espsim.dbc.limits import MAX_SERIES_A, MIN_SERIES_A
from espsim.ecu.calibration import Calibration
from espsim.hil.loop.rig import DEFAULT_ECU
from espsim.hil.loop.run import RunConfig
from espsim.hil.scenarios.scenario import Scenario, reference_amplitude
from espsim.plant.vehicle import Vehicle

if TYPE_CHECKING:
    from espsim.ecu.interface import EcuFactory
    from espsim.hil.campaign.spec import RunSpec
    from espsim.hil.loop.rig import Setup


class SeriesRun(TypedDict):
    amplitude_a: float
    """The amplitude as a multiple of A (the steering angle for 0.3 g)."""
    amplitude_deg: float
    direction: str
    """``left`` or ``right`` first."""
    esp: bool
    yaw_rate_ratio_1s: float | None
    yaw_rate_ratio_1_75s: float | None
    lateral_displacement_m: float | None
    verdict: str | None


class SeriesReport(TypedDict):
    vehicle: str
    mu: float
    calibration: str
    ecu_algorithm: str
    reference_amplitude_deg: float
    runs: list[SeriesRun]
    esp_off_fails: bool
    """Some run with the ESP off fails (the series shows the ESP matters)."""
    esp_on_passes: bool
    """Every run with the ESP on passes."""


def amplitudes(a_ref: float, max_a: float | None = None) -> list[tuple[float, float]]:
    """(multiple of A, degrees): 1.5 A, 2 A, … up to 6.5 A or 270°, whichever is greater."""
    top = max_a * a_ref if max_a is not None else max(6.5 * a_ref, 270.0)
    out = []
    k = 1.5
    while k * a_ref <= top + 1e-9:
        out.append((k, k * a_ref))
        k += 0.5
    if max_a is None and out and out[-1][1] < top - 1e-6:
        out.append((top / a_ref, top))  # the series ends at the limit itself
    return out


def series_scenario(base: Scenario, k: float, direction: str, top_deg: float) -> Scenario:
    """The sine with dwell at ``k`` × A, first towards ``direction``, at most ``top_deg``.
    Given as a multiple of A, so the evaluation knows A (the 1.83 m displacement from 5 A)."""
    params = dataclasses.replace(
        base.params,
        amplitude_deg=None,
        amplitude_a=k,
        direction=direction,
        max_amplitude_deg=top_deg,
    )
    return dataclasses.replace(base, params=params)


SERIES_SCENARIO = "sine-with-dwell"
DIRECTIONS = ("left", "right")


def series_runs(
    a_ref: float, *, max_a: float | None = None, seed: int = 0, **names: object
) -> list[RunSpec]:
    """The series as a campaign's runs, in table order (amplitude, direction, ESP off then
    on): each with ``amplitude_a``, ``direction``, ``max_amplitude_deg``, ``esp``, ``seed``
    and ``names`` (``vehicle``, ``calibration``, ``mu``, ``ecu``: those not None)."""
    from espsim.hil.campaign.spec import make_run

    if max_a is not None and not MIN_SERIES_A <= max_a <= MAX_SERIES_A:  # none, or too many
        raise ParameterError(
            "max_a", "", f"{max_a!r} is outside {MIN_SERIES_A:g}–{MAX_SERIES_A:g} (× A)"
        )
    steps = amplitudes(a_ref, max_a)
    top = max(deg for _, deg in steps) if steps else 0.0
    fixed = {k: v for k, v in names.items() if v is not None}
    return [
        make_run(
            i,
            {
                "scenario": SERIES_SCENARIO,
                **fixed,
                "amplitude_a": k,
                "direction": d,
                "max_amplitude_deg": top,
                "esp": esp,
                "seed": seed,
            },
        )
        for i, (k, d, esp) in enumerate(
            (k, d, esp) for k, _ in steps for d in DIRECTIONS for esp in (False, True)
        )
    ]


def run_series(
    vehicle: str | Vehicle,
    calibration: str | Calibration | None = None,
    *,
    mu: float | None = None,
    max_a: float | None = None,
    seed: int = 0,
    progress: bool | None = None,
    ecu: str | EcuFactory = DEFAULT_ECU,
    workers: int = 1,
) -> SeriesReport:
    """The whole series on ``vehicle`` (on its road, or on ``mu``) as a campaign on
    ``workers`` local processes (1: in this process); ``progress`` shows a bar on stderr
    (None: when stderr is a terminal); ``ecu`` is the ECU algorithm (a plug-in name or
    factory, :mod:`espsim.ecu.plugins`). Names (a vehicle, calibration and ECU by name or
    file) run as :func:`~espsim.hil.campaign.execute.execute_run` runs them; objects travel
    to the workers pickled. A run that raises raises :class:`SeriesError`; a stop signal
    :class:`~espsim.hil.loop.interrupt.RunInterrupted`."""
    import functools

    from espsim.hil.campaign.execute import execute_run
    from espsim.hil.campaign.executors import LocalPool
    from espsim.hil.campaign.results import ResultsWriter
    from espsim.hil.campaign.runner import run_campaign
    from espsim.hil.loop.interrupt import RunInterrupted
    from espsim.hil.loop.rig import resolve

    setup = resolve(SERIES_SCENARIO, vehicle, calibration, mu=mu, ecu=ecu)
    a_ref = reference_amplitude(setup.vehicle)
    by_name = all(isinstance(x, str) or x is None for x in (vehicle, calibration, ecu))
    if by_name:
        runs = series_runs(
            a_ref, max_a=max_a, seed=seed, vehicle=vehicle, calibration=calibration, mu=mu, ecu=ecu
        )
        fn: Callable[[RunSpec], dict[str, object]] = execute_run
    else:
        runs = series_runs(a_ref, max_a=max_a, seed=seed)
        fn = functools.partial(
            execute_run, config=functools.partial(_object_config, setup, top_deg(runs))
        )
    with ResultsWriter(None) as writer:
        outcome = run_campaign(
            runs, LocalPool(workers), writer, fn, progress=progress, label="sine with dwell"
        )
    if outcome.interrupted is not None:
        raise RunInterrupted(outcome.exit_code - 128)
    if outcome.lost is not None:
        raise SeriesError(outcome.lost)
    broken = [r for r in outcome.rows if r.get("error")]
    if broken:
        raise SeriesError(f"{len(broken)} of {len(runs)} series runs raised: {broken[0]['error']}")
    rows = [_series_row(r, a_ref) for r in outcome.rows]
    return {
        "vehicle": setup.vehicle.name,
        "mu": setup.vehicle.road.mu,
        "calibration": setup.calibration.name,
        "ecu_algorithm": setup.ecu_name,
        "reference_amplitude_deg": a_ref,
        "runs": rows,
        "esp_off_fails": any(r["verdict"] != "pass" for r in rows if not r["esp"]),
        "esp_on_passes": all(r["verdict"] == "pass" for r in rows if r["esp"]),
    }


class SeriesError(EspsimError):
    """A series run raised, or a worker process died: the series has no table."""


def top_deg(runs: list[RunSpec]) -> float:
    """The series' largest amplitude (°), every run's ``max_amplitude_deg``."""
    return float(runs[0].params["max_amplitude_deg"]) if runs else 0.0  # type: ignore[arg-type]


def _object_config(setup: Setup, top: float, run: RunSpec) -> RunConfig:
    """The run of a series on a vehicle, calibration or ECU given as objects."""
    p = run.params
    scenario = series_scenario(
        setup.scenario,
        float(p["amplitude_a"]),  # type: ignore[arg-type]
        str(p["direction"]),
        top,
    )
    return RunConfig(
        scenario,
        setup.vehicle,
        setup.calibration,
        esp=bool(p["esp"]),
        seed=run.seed,
        ecu=setup.ecu,
    )


def _series_row(row: dict[str, object], a_ref: float) -> SeriesRun:
    def metric(name: str) -> float | None:
        value = row.get(f"m.{name}")
        return float(value) if isinstance(value, (int, float)) else None

    k = float(row["amplitude_a"])  # type: ignore[arg-type]
    verdict = row.get("verdict")
    return {
        "amplitude_a": k,
        "amplitude_deg": k * a_ref,
        "direction": str(row["direction"]),
        "esp": bool(row["esp"]),
        "yaw_rate_ratio_1s": metric("yaw_rate_ratio_1s"),
        "yaw_rate_ratio_1_75s": metric("yaw_rate_ratio_1_75s"),
        "lateral_displacement_m": metric("lateral_displacement_m"),
        "verdict": verdict if isinstance(verdict, str) else None,
    }
