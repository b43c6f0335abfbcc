"""Vehicle models, chosen by name: pure functions of state, inputs and parameters.

Every model has ``initial_state(speed_mps)`` and ``step(state, inputs, dt) -> state``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from espsim.dbc.errors import ParameterError
from espsim.plant.models.bicycle import BilinearBicycle, LinearBicycle, bicycle_matrices
from espsim.plant.models.four_wheel import FourWheel, WheelForces
from espsim.plant.models.state import WHEEL_NAMES, Inputs, VehicleState, Wheels
from espsim.plant.vehicle import Vehicle


class VehicleModel(Protocol):
    name: str
    vehicle: Vehicle

    def initial_state(self, speed_mps: float) -> VehicleState: ...

    def step(self, s: VehicleState, u: Inputs, dt: float) -> VehicleState: ...


MODELS: dict[str, Callable[[Vehicle], VehicleModel]] = {
    "linear": LinearBicycle,
    "bilinear": BilinearBicycle,
    "four-wheel": FourWheel,
}
DEFAULT_MODEL = "four-wheel"


def make_model(name: str, vehicle: Vehicle) -> VehicleModel:
    """The model called ``name`` (``linear``, ``bilinear``, ``four-wheel``) for ``vehicle``."""
    try:
        factory = MODELS[name]
    except KeyError:
        raise ParameterError(
            "model", "name", f"{name!r} is not a model; choose from {', '.join(MODELS)}"
        ) from None
    return factory(vehicle)


__all__ = [
    "DEFAULT_MODEL",
    "MODELS",
    "WHEEL_NAMES",
    "BilinearBicycle",
    "FourWheel",
    "Inputs",
    "LinearBicycle",
    "VehicleModel",
    "VehicleState",
    "WheelForces",
    "Wheels",
    "bicycle_matrices",
    "make_model",
]
