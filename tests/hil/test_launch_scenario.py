"""The launch scenario (issue 13 §6): full throttle from standstill spins the driven wheels on
a slippery road, much less on a dry one."""

from __future__ import annotations

from pathlib import Path

import pytest

from espsim.dbc.errors import ParameterError
from espsim.dbc.units import GRAVITY
from espsim.hil.loop.rig import resolve
from espsim.hil.loop.run import RunConfig, run_lockstep
from espsim.hil.report.metrics import metrics
from espsim.hil.scenarios.scenario import available_scenarios, load_scenario
from espsim.plant.vehicle import load_vehicle

TIRE_PEAK_SLIP = 0.2
"""No passenger tire has its longitudinal force peak beyond 20 % slip (typically 8–15 %)."""


def _run(scenario: str | Path, vehicle: str = "sedan", mu: float | None = None) -> dict:
    setup = resolve(str(scenario), vehicle, mu=mu)
    # the plant alone (ESP off: no TCS), whose physics these tests judge
    cfg = RunConfig(setup.scenario, setup.vehicle, setup.calibration, esp=False, bus="inproc")
    report = metrics(cfg, run_lockstep(cfg))
    assert report["verdict"] in ("pass", "fail")  # the driven slip after 0.5 s
    return report["metrics"]


@pytest.fixture(scope="module")
def icy() -> dict:
    return _run("launch", mu=0.2)


@pytest.fixture(scope="module")
def dry() -> dict:
    return _run("launch", mu=0.9)


def test_full_throttle_on_ice_spins_the_driven_wheels(icy: dict, dry: dict) -> None:
    assert icy["driven_wheels"] == "FL+FR"  # the sedan is front-wheel driven
    assert icy["driven_slip_mean"] > 5 * TIRE_PEAK_SLIP
    assert icy["driven_slip_max"] > icy["driven_slip_mean"]
    assert dry["driven_slip_mean"] < 0.5 * icy["driven_slip_mean"]


def test_the_car_accelerates_at_what_its_driven_axle_can_hold(icy: dict, dry: dict) -> None:
    vehicle = load_vehicle("sedan").body
    front_share = vehicle.cg_to_rear_axle_m / (
        vehicle.cg_to_front_axle_m + vehicle.cg_to_rear_axle_m
    )
    for mu, m in ((0.2, icy), (0.9, dry)):
        # at most the static front load's friction (the load moves rearwards as it pulls)
        assert 0.0 < m["mean_acceleration_mps2"] < mu * GRAVITY * front_share
    assert dry["mean_acceleration_mps2"] > 2.5 * icy["mean_acceleration_mps2"]
    # on ice it may not reach the target speed at all in the run
    assert icy["time_to_target_s"] is None or dry["time_to_target_s"] < icy["time_to_target_s"]
    assert abs(icy["heading_change_deg"]) < 0.5  # straight ahead on one friction


def test_an_open_differential_on_split_mu_pulls_like_the_slippery_side(
    tmp_path: Path, icy: dict
) -> None:
    """Equal torque to both front wheels: the wheel on ice spins, so the wheel on asphalt gets no
    more torque than it (the spinning wheel's friction plus what spins it up); the car pulls
    far weaker than on asphalt, a little better than on ice, and straight."""
    text = load_scenario("launch").path.read_text()
    split = tmp_path / "split.toml"
    split.write_text(text + "mu_left = 0.9\nmu_right = 0.2\n")
    m = _run(split)
    dry = _run("launch", mu=0.9)
    split_accel = m["mean_acceleration_mps2"]
    assert icy["mean_acceleration_mps2"] <= split_accel < 0.3 * dry["mean_acceleration_mps2"]
    assert m["driven_slip_max"] > 5 * TIRE_PEAK_SLIP
    assert abs(m["heading_change_deg"]) < 2.0


def test_the_scenario_is_packaged() -> None:
    assert "launch" in available_scenarios()
    scenario = load_scenario("launch")
    assert scenario.maneuver == "launch"
    assert scenario.initial_speed_kph == 0.0


def test_split_mu_needs_both_sides(tmp_path: Path) -> None:
    text = load_scenario("launch").path.read_text()
    bad = tmp_path / "one_side.toml"
    bad.write_text(text + "mu_left = 0.9\n")
    with pytest.raises(ParameterError) as info:
        load_scenario(bad)
    assert (info.value.file, info.value.key) == (str(bad), "launch.mu_left")
