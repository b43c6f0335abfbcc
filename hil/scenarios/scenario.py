"""Scenarios: test manoeuvres as TOML data files (``hil/scenarios/*.toml`` or any path).

A scenario names a manoeuvre kind, the entry speed, the duration, optionally the road friction,
and a table of the manoeuvre's own parameters. Each kind (:mod:`~espsim.hil.scenarios.maneuvers`)
knows how to drive the car (:class:`espsim.plant.driver.DriverInput`) and how to evaluate the
recorded run.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from espsim.dbc.errors import ParameterError
from espsim.dbc.limits import MAX_REALTIME_DURATION_S, MIN_RUN_DURATION_S
from espsim.dbc.paramfile import (
    above_below,
    between,
    build,
    packaged,
    param,
    read_toml,
    resolve,
)
from espsim.hil.report.trace import Trace, TruthTrace
from espsim.hil.scenarios.braking import SplitMuParams
from espsim.hil.scenarios.estimates import estimation_errors
from espsim.hil.scenarios.kind import Maneuver
from espsim.hil.scenarios.maneuvers import (  # re-exported: the kinds and their parameters
    MANEUVERS,
    DoubleLaneChangeParams,
    SineWithDwellParams,
    SlowlyIncreasingSteerParams,
    StepSteerParams,
    lane_change_path,
    lane_change_sections,
    reference_amplitude,
)
from espsim.plant.driver import DriverInput
from espsim.plant.vehicle import Vehicle

__all__ = [
    "MANEUVERS",
    "SCENARIO_DIR",
    "DoubleLaneChangeParams",
    "Maneuver",
    "Scenario",
    "SineWithDwellParams",
    "SlowlyIncreasingSteerParams",
    "SplitMuParams",
    "StepSteerParams",
    "available_scenarios",
    "lane_change_path",
    "lane_change_sections",
    "load_scenario",
    "on_road",
    "reference_amplitude",
]

SCENARIO_DIR = Path(__file__).resolve().parent


@dataclass(frozen=True)
class _Header:
    description: str = param()
    maneuver: str = param()
    initial_speed_kph: float = param(between(0.0, 300.0), "km/h", "0: from standstill")
    duration_s: float = param(
        between(MIN_RUN_DURATION_S, MAX_REALTIME_DURATION_S), "s", "how long the run lasts"
    )
    mu: float | None = param(above_below(0.0, 2.0), "-", "road friction", default=None)
    grade_pct: float = param(
        between(-50.0, 50.0), "%", "road grade along the start heading (+: uphill)", default=0.0
    )
    bank_deg: float = param(
        between(-30.0, 30.0), "deg", "road bank across it (+: the left side higher)", default=0.0
    )


# -- the scenario -------------------------------------------------------------------------
@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    maneuver: str
    initial_speed_kph: float
    duration_s: float
    mu: float | None
    params: Any
    path: Path
    grade_pct: float = 0.0
    """Road grade, % (rise over run × 100) along the start heading; + uphill."""
    bank_deg: float = 0.0
    """Road bank, deg, across the start heading; + the left side higher."""

    @property
    def kind(self) -> Maneuver:
        return MANEUVERS[self.maneuver]

    def amplitude_deg(self, vehicle: Vehicle) -> tuple[float | None, float | None]:
        """(steering amplitude in deg, reference amplitude A) for a sine with dwell."""
        if self.maneuver != "sine-with-dwell":
            return None, None
        p: SineWithDwellParams = self.params
        a_ref = reference_amplitude(vehicle) if p.amplitude_a is not None else None
        if p.amplitude_deg is not None:
            return min(p.amplitude_deg, p.max_amplitude_deg), a_ref
        assert a_ref is not None and p.amplitude_a is not None
        return min(p.amplitude_a * a_ref, p.max_amplitude_deg), a_ref

    def driver(self, vehicle: Vehicle) -> DriverInput:
        """The driver inputs of this scenario for ``vehicle`` (on its road's grade and bank)."""
        driver = self.kind.driver(self, vehicle)
        if self.grade_pct or self.bank_deg:
            grade, bank = self.grade_pct / 100.0, math.tan(math.radians(self.bank_deg))
            driver = dataclasses.replace(driver, grade=grade, bank=bank)
        return driver

    def evaluate(self, trace: Trace, truth: TruthTrace | None, vehicle: Vehicle) -> dict[str, Any]:
        """Metrics and verdict from the recorded CAN signals (and the plant's truth if needed),
        and, when both are there, how far the ECU's reported estimates were from the truth."""
        result = self.kind.evaluate(self, trace, truth, vehicle)
        esp_t, esp_speed = trace.signal("ESP_Status", "ESP_VehicleSpeed")
        if truth is None or esp_t.size == 0:
            return result
        _, esp_beta = trace.signal("ESP_Status", "ESP_SideSlipAngle")
        _, esp_state = trace.signal("ESP_Status", "ESP_State")
        estimated = esp_state != ESP_STATE_INIT  # in Init the ECU has no estimate yet
        speed = np.hypot(truth.array("vx"), truth.array("vy"))
        errors = estimation_errors(
            truth.array("t"),
            speed,
            truth.array("beta"),
            esp_t[estimated] - trace.start,
            esp_speed[estimated],
            esp_beta[estimated],
        )
        return {**result, **errors}


ESP_STATE_INIT = 0
"""``ESP_Status.ESP_State`` while the ECU starts: it sends, but has estimated nothing yet (a
real-time ECU process starts before the plant's first frame, reporting 0 km/h)."""


def on_road(
    scenario: Scenario, vehicle: Vehicle, mu: float | None = None
) -> tuple[Scenario, Vehicle]:
    """The scenario and the vehicle on the road friction that applies: ``mu`` (the user's
    choice) over the scenario's over the vehicle's own."""
    mu = mu if mu is not None else scenario.mu
    if mu is None:
        return scenario, vehicle
    return dataclasses.replace(scenario, mu=mu), vehicle.with_mu(mu)


# -- files --------------------------------------------------------------------------------
def available_scenarios() -> list[str]:
    return packaged(SCENARIO_DIR)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A packaged scenario by name, or a TOML file by path; every key checked."""
    path = resolve(name_or_path, SCENARIO_DIR, "scenario")
    return scenario_from_data(read_toml(path), path)


def scenario_from_data(toml: dict[str, Any], path: Path) -> Scenario:
    """The scenario in ``toml`` (a scenario file's tables, as read from ``path``)."""
    data = dict(toml)
    file = str(path)
    kind = data.get("maneuver")
    if not isinstance(kind, str) or kind not in MANEUVERS:  # a list or table is no kind
        raise ParameterError(
            file, "maneuver", f"{kind!r} is not one of {', '.join(repr(k) for k in MANEUVERS)}"
        )
    table = data.pop(kind, None)
    if table is None:
        raise ParameterError(file, kind, "missing table")
    header = build(_Header, data, file)
    params: Any = build(MANEUVERS[kind].params, table, file, kind)
    if kind == "sine-with-dwell" and (params.amplitude_deg is None) == (params.amplitude_a is None):
        raise ParameterError(
            file, f"{kind}.amplitude_deg", "give exactly one of amplitude_deg and amplitude_a"
        )
    if kind == "launch" and (params.mu_left is None) != (params.mu_right is None):
        raise ParameterError(file, f"{kind}.mu_left", "give both mu_left and mu_right, or neither")
    return Scenario(
        path.stem,
        header.description,
        kind,
        header.initial_speed_kph,
        header.duration_s,
        header.mu,
        params,
        path,
        header.grade_pct,
        header.bank_deg,
    )
