"""The braking-in-turn verdict (hil/scenarios/turn_braking.py, issue 14 §4): the yaw rate at
ISO 7975's t0 + 1 s within the reference model's bound for the held steering, |β| within its
bound while braking."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from espsim.dbc.units import GRAVITY
from espsim.hil.loop.rig import resolve
from espsim.hil.loop.run import RunConfig, run_lockstep
from espsim.hil.report.metrics import metrics
from espsim.hil.scenarios.scenario import load_scenario
from espsim.hil.scenarios.turn_braking import YAW_RATE_TOLERANCE_DEG_S, yaw_rate_bound
from espsim.plant.vehicle import load_vehicle


def test_the_bound_is_the_held_steering_s_yaw_rate_or_what_the_road_carries() -> None:
    car = load_vehicle("sedan")
    wheelbase, kus = car.wheelbase_m, car.understeer_gradient
    delta = 0.05
    speeds = np.array([5.0, 20.0, 40.0])
    bound = yaw_rate_bound(speeds, delta, wheelbase, kus, 0.9)
    steady = speeds * delta / (wheelbase + kus * speeds**2)
    road = 0.9 * GRAVITY / speeds
    assert bound == pytest.approx(np.minimum(steady, road))
    assert bound[0] == pytest.approx(steady[0]) and bound[2] == pytest.approx(road[2])


@pytest.mark.parametrize("brake_bar", [40.0, 150.0])
@pytest.mark.parametrize("esp", [True, False])
def test_braking_in_a_turn_judges_the_yaw_rate_against_its_bound(
    esp: bool, brake_bar: float, tmp_path: Path
) -> None:
    """At 40 bar the car without ESP tucks in (yaw rate beyond the bound); at 150 bar its
    locked wheels slide (β beyond the bound); the ESP+ABS passes both."""
    text = load_scenario("braking-in-turn").path.read_text()
    scenario = tmp_path / "turn.toml"
    scenario.write_text(text.replace("brake_bar = 40.0", f"brake_bar = {brake_bar}"))
    setup = resolve(str(scenario), "sedan")
    cfg = RunConfig(setup.scenario, setup.vehicle, setup.calibration, esp=esp, bus="inproc")
    result = run_lockstep(cfg)
    report = metrics(cfg, result)
    m = report["metrics"]
    p = setup.scenario.params
    t, r = result.truth.array("t"), result.truth.array("r")
    t1 = p.brake_start_s + p.after_s
    assert m["yaw_rate_after_deg_s"] == pytest.approx(math.degrees(abs(np.interp(t1, t, r))))
    assert m["yaw_rate_bound_after_deg_s"] < m["yaw_rate_before_deg_s"]  # slower: smaller
    inside = m["yaw_rate_after_deg_s"] <= m["yaw_rate_bound_after_deg_s"] + YAW_RATE_TOLERANCE_DEG_S
    slip_ok = m["max_side_slip_braking_deg"] <= m["side_slip_bound_deg"]
    assert report["verdict"] == ("pass" if inside and slip_ok else "fail")
    # the ESP+ABS keeps the yaw rate within its bound; without it the car tucks in
    assert report["verdict"] == ("pass" if esp else "fail")
