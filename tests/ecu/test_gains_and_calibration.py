"""LQR gain schedule, calibration files and ``espsim calibrate``."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from espsim.dbc.errors import ParameterError
from espsim.ecu.calibration import CALIBRATION_DIR, available_calibrations, load_calibration
from espsim.ecu.gains import GainSchedule, design_model, lqr_gain
from espsim.ecu.model import Bicycle, discretise
from espsim.hil.cli import main


def test_seed_001_gain() -> None:
    cal = load_calibration("article")
    model = Bicycle.nominal(cal.vehicle, cal.controller.cornering_stiffness_scale)
    k = lqr_gain(model, 22.0, cal.controller.q_vy, cal.controller.q_r, cal.controller.r_mz)
    assert k[0] == pytest.approx(-89.153, abs=5e-4)
    assert k[1] == pytest.approx(2466.238, abs=5e-4)


@pytest.mark.parametrize("name", available_calibrations())
def test_the_table_is_the_lqr_on_the_car_at_the_friction_limit(name: str) -> None:
    cal = load_calibration(name)
    c = cal.controller
    model = design_model(cal.vehicle, c)
    nominal = Bicycle.nominal(cal.vehicle, c.cornering_stiffness_scale)
    assert model.cr == pytest.approx(nominal.cr * c.limit_rear_stiffness_scale)
    a, _, _ = model.matrices(22.0)
    assert max(np.linalg.eigvals(np.array(a)).real) > 0, "the design model is the unstable car"
    table = GainSchedule.build(cal.vehicle, c)
    k = lqr_gain(model, 22.0, c.q_vy, c.q_r, c.r_mz)
    assert table.gain(22.0) == pytest.approx(k)  # 22 m/s is a table speed
    k_linear = lqr_gain(nominal, 22.0, c.q_vy, c.q_r, c.r_mz)
    assert k[1] > 5 * k_linear[1], "a real yaw-rate feedback, not a nudge of stable poles"


@pytest.mark.parametrize("name", available_calibrations())
def test_schedule_is_finite_monotonic_and_stabilising(name: str) -> None:
    cal = load_calibration(name)
    table = GainSchedule.build(cal.vehicle, cal.controller)
    assert table.speeds_mps[0] == 5.0
    assert table.speeds_mps[-1] == 70.0
    assert all(math.isfinite(k) for pair in table.gains for k in pair)
    k_r = [k for _, k in table.gains]
    assert all(b > a for a, b in itertools.pairwise(k_r)), "yaw-rate gain rises with speed"
    assert all(k < 0 for k, _ in table.gains), "side slip beyond the bound: counter moment"
    c = cal.controller
    models = (
        design_model(cal.vehicle, c),
        Bicycle.nominal(cal.vehicle, c.cornering_stiffness_scale),
    )
    for model in models:  # the car at the limit and the same car in its linear range
        for v, k in zip(table.speeds_mps, table.gains, strict=True):
            a, _, b_mz = model.matrices(v)
            closed = np.array(a) - np.outer(b_mz, k)
            assert max(np.linalg.eigvals(closed).real) < 0, (model, v)


def test_schedule_interpolates_and_holds_its_ends() -> None:
    cal = load_calibration("article")
    table = GainSchedule.build(cal.vehicle, cal.controller)
    k20, k21 = table.gain(20.0), table.gain(21.0)
    mid = table.gain(20.5)
    assert mid == pytest.approx(((k20[0] + k21[0]) / 2, (k20[1] + k21[1]) / 2))
    assert table.gain(1.0) == table.gains[0]
    assert table.gain(200.0) == table.gains[-1]


def test_discretisation_matches_expm() -> None:
    from scipy.linalg import expm

    cal = load_calibration("article")
    model = Bicycle.nominal(cal.vehicle)
    for vx in (3.0, 5.0, 22.0, 60.0):
        a, b_delta, b_mz = model.matrices(vx)
        f, (g_delta, _) = discretise(a, (b_delta, b_mz), 0.01)
        big = np.zeros((3, 3))
        big[:2, :2] = np.array(a) * 0.01
        big[:2, 2] = np.array(b_delta) * 0.01
        exact = expm(big)
        assert np.allclose(np.array(f), exact[:2, :2], rtol=0, atol=1e-4 * np.abs(exact).max())
        assert np.allclose(np.array(g_delta), exact[:2, 2], rtol=1e-3)


def test_calibration_errors_name_file_key_value(tmp_path: Path) -> None:
    text = (CALIBRATION_DIR / "article.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("r_mz = 3e-6", "r_mz = -3e-6"))
    with pytest.raises(
        ParameterError, match=r"bad\.toml: controller\.r_mz: -3e-06 must be in \[1e-12, 1\]"
    ):
        load_calibration(bad)
    bad.write_text(text.replace('kind = "kf"', 'kind = "particle"'))
    with pytest.raises(ParameterError, match=r"estimator\.kind: 'particle' is not one of"):
        load_calibration(bad)
    bad.write_text(text.replace("schedule_max_speed_mps = 70.0", "schedule_max_speed_mps = 2.0"))
    with pytest.raises(ParameterError, match="schedule_max_speed_mps"):
        load_calibration(bad)


def _article_limit_gain(speed: float) -> tuple[float, float]:
    c = load_calibration("article").controller
    return lqr_gain(
        design_model(load_calibration("article").vehicle, c), speed, c.q_vy, c.q_r, c.r_mz
    )


def test_calibrate_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", "--calibration", "article", "--speed", "22", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    [row] = data["gain_schedule"]
    assert row["speed_mps"] == 22.0
    assert row["K"][0] == pytest.approx(list(_article_limit_gain(22.0)), rel=1e-9)
    assert data["lqr"]["limit_rear_stiffness_scale"] == 0.0
    assert data["filter"]["kind"] == "kf"
    assert data["filter"]["yaw_rate_noise_rad_s"] == 0.01
    assert main(["calibrate", "--calibration", "article", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["gain_schedule"]) == 66
    assert all(len(r["K"]) == 1 and len(r["K"][0]) == 2 for r in data["gain_schedule"])


def test_calibrate_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", "--calibration", "article"]) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.split()[:1] == ["22"])
    k_vy, k_r = _article_limit_gain(22.0)
    assert row.split() == ["22", f"{k_vy:.3f}", f"{k_r:.3f}"]
