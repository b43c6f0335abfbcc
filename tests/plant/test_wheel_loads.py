"""Wheel loads of the four-wheel model: load transfer never creates or loses weight, also
when a wheel lifts (issue 13, §2)."""

from __future__ import annotations

import dataclasses
import itertools
import math

import pytest

from espsim.dbc.units import GRAVITY
from espsim.plant.driver import Constant, DriverInput
from espsim.plant.models import make_model
from espsim.plant.models.four_wheel import FourWheel
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import Vehicle, load_vehicle

SEDAN = load_vehicle("sedan")


def _tippy(vehicle: Vehicle) -> Vehicle:
    """The sedan with a high CG and a soft front anti-roll bar: its inner rear wheel lifts."""
    body = dataclasses.replace(vehicle.body, cg_height_m=0.9, roll_stiffness_front_share=0.2)
    return dataclasses.replace(vehicle, body=body)


def _model(vehicle: Vehicle) -> FourWheel:
    model = make_model("four-wheel", vehicle)
    assert isinstance(model, FourWheel)
    return model


def _roll_moment(model: FourWheel, fz: tuple[float, ...]) -> float:
    """N·m about the centre line carried by the load difference between right and left."""
    half_track = model.vehicle.body.track_width_m / 2.0
    return ((fz[1] - fz[0]) + (fz[3] - fz[2])) * half_track


@pytest.mark.parametrize("vehicle", [SEDAN, _tippy(SEDAN)], ids=["sedan", "tippy"])
def test_the_loads_always_sum_to_the_weight_and_are_never_negative(vehicle: Vehicle) -> None:
    model = _model(vehicle)
    weight = model.mass * GRAVITY
    for ax, ay in itertools.product((-15.0, -9.0, -3.0, 0.0, 4.0, 12.0), (-14, -8.7, -2, 0, 6, 14)):
        fz = model.loads(ax, ay)
        assert min(fz) >= 0.0, (ax, ay, fz)
        assert sum(fz) == pytest.approx(weight, rel=1e-12), (ax, ay, fz)


def test_a_lifting_wheel_moves_its_roll_moment_to_the_other_axle() -> None:
    model = _model(_tippy(SEDAN))
    h = model.vehicle.body.cg_height_m
    lifted = 0
    for ay in (2.0, 4.0, 6.0, 8.7, 10.0):
        fz = model.loads(0.0, ay)
        if min(fz) == 0.0:
            lifted += 1
            if fz[1] > 0.0 and fz[3] > 0.0 and min(fz[0], fz[2]) == 0.0 < max(fz[0], fz[2]):
                # one inner wheel up, the other axle still takes the rest of the moment
                assert _roll_moment(model, fz) == pytest.approx(model.mass * ay * h, rel=1e-9)
        else:
            assert _roll_moment(model, fz) == pytest.approx(model.mass * ay * h, rel=1e-9)
    assert lifted >= 1  # the case is exercised


def test_without_lift_the_loads_are_the_plain_transfer_terms() -> None:
    model = _model(SEDAN)
    f0, _, r0, _ = model.static_fz
    for ax, ay in ((0.0, 0.0), (-3.0, 2.0), (1.5, -4.0)):
        lon = model.long_transfer * ax
        lat_f, lat_r = model.lat_transfer[0] * ay, model.lat_transfer[1] * ay
        plain = (f0 - lon - lat_f, f0 - lon + lat_f, r0 + lon - lat_r, r0 + lon + lat_r)
        assert model.loads(ax, ay) == plain  # bit for bit


def test_in_a_hard_turn_with_wheel_lift_no_weight_is_created() -> None:
    vehicle = _tippy(SEDAN)
    driver = DriverInput("steady turn", 25.0, 3.0, Constant(120.0))
    sim = PlantSimulation(vehicle, driver)
    model = sim.model
    assert isinstance(model, FourWheel)
    weight = model.mass * GRAVITY
    sums: list[float] = []
    lifted_steps = 0
    while sim.t < driver.duration_s:
        sim.step()
        fz = model.forces(sim.state, sim.inputs).fz
        sums.append(sum(fz))
        lifted_steps += min(fz) == 0.0
        assert all(math.isfinite(x) for x in fz)
    assert lifted_steps > 100  # a wheel is up for more than 0.1 s
    assert max(abs(s - weight) for s in sums) < 1e-6 * weight
