"""The FMVSS 126 sine-with-dwell series (S7.9): every amplitude, both directions, ESP off
and on, in lockstep; its table is ``espsim series``."""

from __future__ import annotations

import dataclasses
import sys
from typing import TYPE_CHECKING, TypedDict

from espsim.dbc.errors import ParameterError
from espsim.dbc.limits import MAX_SERIES_A, MIN_SERIES_A
from espsim.ecu.calibration import Calibration
from espsim.hil.loop.rig import DEFAULT_ECU
from espsim.hil.loop.run import RunConfig, run_lockstep
from espsim.hil.report.metrics import metrics
from espsim.hil.scenarios.scenario import Scenario, load_scenario, reference_amplitude
from espsim.plant.vehicle import Vehicle

if TYPE_CHECKING:
    from espsim.ecu.interface import EcuFactory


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


def run_series(
    vehicle: Vehicle,
    calibration: Calibration,
    *,
    max_a: float | None = None,
    seed: int = 0,
    progress: bool | None = None,
    ecu: str | EcuFactory = DEFAULT_ECU,
) -> SeriesReport:
    """The whole series on ``vehicle`` (on its road); ``progress`` shows a bar on stderr
    (None: when stderr is a terminal); ``ecu`` is the ECU algorithm (a plug-in name or
    factory, :mod:`espsim.ecu.plugins`)."""
    from tqdm import tqdm

    if max_a is not None and not MIN_SERIES_A <= max_a <= MAX_SERIES_A:  # none, or too many
        raise ParameterError(
            "max_a", "", f"{max_a!r} is outside {MIN_SERIES_A:g}–{MAX_SERIES_A:g} (× A)"
        )
    base = load_scenario("sine-with-dwell")
    a_ref = reference_amplitude(vehicle)
    steps = amplitudes(a_ref, max_a)
    rows: list[SeriesRun] = []
    jobs = [
        (k, deg, d, esp) for k, deg in steps for d in ("left", "right") for esp in (False, True)
    ]
    top = max(deg for _, deg in steps) if steps else 0.0
    disable = None if progress is None else not progress
    for k, deg, direction, esp in tqdm(
        jobs, desc="sine with dwell", unit="run", file=sys.stderr, disable=disable
    ):
        scenario = series_scenario(base, k, direction, top)
        cfg = RunConfig(scenario, vehicle, calibration, esp=esp, seed=seed, ecu=ecu)
        report = metrics(cfg, run_lockstep(cfg))
        m = report["metrics"]
        rows.append(
            {
                "amplitude_a": k,
                "amplitude_deg": deg,
                "direction": direction,
                "esp": esp,
                "yaw_rate_ratio_1s": m.get("yaw_rate_ratio_1s"),
                "yaw_rate_ratio_1_75s": m.get("yaw_rate_ratio_1_75s"),
                "lateral_displacement_m": m.get("lateral_displacement_m"),
                "verdict": report["verdict"],
            }
        )
    return {
        "vehicle": vehicle.name,
        "mu": vehicle.road.mu,
        "calibration": calibration.name,
        "ecu_algorithm": cfg.ecu_name if rows else str(ecu),
        "reference_amplitude_deg": a_ref,
        "runs": rows,
        "esp_off_fails": any(r["verdict"] != "pass" for r in rows if not r["esp"]),
        "esp_on_passes": all(r["verdict"] == "pass" for r in rows if r["esp"]),
    }
