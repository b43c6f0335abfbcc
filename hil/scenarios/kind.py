"""What every manoeuvre kind is made of (:class:`Maneuver`) and the helpers the kinds share."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from espsim.dbc.units import KPH_PER_MPS
from espsim.hil.report.trace import Trace, TruthTrace
from espsim.plant.driver import DriverInput
from espsim.plant.vehicle import Vehicle

if TYPE_CHECKING:
    from espsim.hil.scenarios.scenario import Scenario


@dataclass(frozen=True)
class Maneuver:
    """One kind: its parameter table, how it drives the car, how its run is judged."""

    params: type
    driver: Callable[[Scenario, Vehicle], DriverInput]
    evaluate: Callable[[Scenario, Trace, TruthTrace | None, Vehicle], dict[str, Any]]
    description: str
    streaming: bool = False
    """Its runs stream (:class:`~espsim.hil.report.stream.StreamTrace`, bounded memory, up to
    :data:`~espsim.dbc.limits.MAX_LOCKSTEP_DURATION_S`) instead of keeping a whole trace."""


def entry_speed_mps(s: Scenario) -> float:
    """The scenario's initial speed, m/s."""
    return s.initial_speed_kph / KPH_PER_MPS


def road_mu(s: Scenario) -> Callable[[float], Any]:
    """The scenario's road friction on every wheel over time (None: the vehicle's own)."""
    if s.mu is None:
        return lambda t: None
    mu = s.mu
    return lambda t: (mu, mu, mu, mu)


def ramp(level: float, start_s: float, ramp_s: float) -> Callable[[float], float]:
    """0 until ``start_s``, then a linear rise to ``level`` in ``ramp_s`` seconds, held."""

    def profile(t: float) -> float:
        return level * min(1.0, max(0.0, (t - start_s) / ramp_s))

    return profile
