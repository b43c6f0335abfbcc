"""``espsim export-fmu --plant``: the plant as an FMU, simulated with fmpy against the native
plant in an ISO 7401 step steer; an ESP brake request through the FMU's inputs."""

from __future__ import annotations

import math
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from espsim.hil.cli import main
from espsim.plant.driver import DriverInput, StepSteer
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import load_vehicle

STEER = StepSteer(40.0, start_s=1.0, rate_deg_s=400.0)
SECONDS = 4.0
SPEED_KPH = 80.0


@pytest.fixture(scope="module")
def plant_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    pytest.importorskip("fmpy")
    pytest.importorskip("pythonfmu")
    out = tmp_path_factory.mktemp("plant") / "plant.fmu"
    assert main(["export-fmu", "--plant", str(out), "--vehicle", "sedan"]) == 0
    return out


def _simulate(fmu: Path, step_s: float, inputs: np.ndarray, **start: Any) -> np.ndarray:
    """fmpy's simulate_fmu on an instance prepared for pythonfmu's module bug."""
    import fmpy

    from espsim.hil.fmi.fmu import prepare_pythonfmu

    md = fmpy.read_model_description(str(fmu))
    folder = fmpy.extract(str(fmu))
    try:
        prepare_pythonfmu(folder)
        instance = fmpy.instantiate_fmu(folder, md, "CoSimulation")
        try:
            result: np.ndarray = fmpy.simulate_fmu(
                folder,
                model_description=md,
                fmu_instance=instance,
                stop_time=SECONDS,
                step_size=step_s,
                output_interval=step_s,
                input=inputs,
                start_values=start,
            )
        finally:
            instance.freeInstance()
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return result


def _native() -> tuple[np.ndarray, np.ndarray]:
    """The native plant's yaw rate (deg/s) every 1 ms step, from t = 0."""
    sim = PlantSimulation(
        load_vehicle("sedan"),
        DriverInput("step", SPEED_KPH / 3.6, SECONDS, steering_wheel_deg=STEER),
    )
    yaw = [math.degrees(sim.state.r)]
    ay = [sim.state.ay]
    while sim.t < SECONDS - 1e-9:
        sim.step()
        yaw.append(math.degrees(sim.state.r))
        ay.append(sim.state.ay)
    return np.array(yaw), np.array(ay)


def _steering() -> np.ndarray:
    t = np.arange(0.0, SECONDS + 1e-9, 0.001)
    return np.array(
        [(ti, STEER(ti)) for ti in t], dtype=[("time", float), ("steering_wheel_deg", float)]
    )


def test_the_plant_fmu_follows_a_step_steer_like_the_native_plant(plant_fmu: Path) -> None:
    yaw, ay = _native()
    assert yaw.max() > 15.0  # a real step-steer response (about 19 deg/s at 80 km/h)
    fine = _simulate(plant_fmu, 0.001, _steering())
    assert len(fine) == len(yaw)
    # 1 ms communication steps: the FMU steps the same plant with the same inputs
    assert np.max(np.abs(fine["yaw_rate_deg_s"] - yaw)) < 1e-9
    assert np.max(np.abs(fine["lat_accel_mps2"] - ay)) < 1e-9
    assert fine["steering_wheel_deg_applied"][-1] == pytest.approx(40.0)
    # 10 ms steps hold the steering over each step (fmpy sets inputs at the step start)
    coarse = _simulate(plant_fmu, 0.01, _steering())
    index = np.rint(coarse["time"] / 0.001).astype(int)
    difference = np.max(np.abs(coarse["yaw_rate_deg_s"] - yaw[index]))
    assert 0.0 < difference < 1.0, difference  # deg/s (0.58 measured) against a 19 deg/s peak


def test_a_brake_request_through_the_fmu_inputs_slows_the_car(plant_fmu: Path) -> None:
    t = np.array([0.0, 0.5, 0.5, SECONDS])
    controls = np.array(
        [(ti, ti >= 0.5, 40.0 if ti >= 0.5 else 0.0) for ti in t],
        dtype=[("time", float), ("esp_control_FL", bool), ("esp_target_FL_bar", float)],
    )
    result = _simulate(plant_fmu, 0.001, controls)
    assert result["wheel_pressure_FL_bar"][-1] == pytest.approx(40.0, abs=1.0)
    assert result["wheel_pressure_FR_bar"][-1] < 0.5  # only the wheel asked for
    assert result["speed_mps"][-1] < SPEED_KPH / 3.6 - 2.0
    assert result["yaw_rate_deg_s"][-1] > 0.1  # braking the front left yaws the car left


def test_export_fmu_names_a_wrong_vehicle(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("pythonfmu")
    assert main(["export-fmu", "--plant", str(tmp_path / "p.fmu"), "--vehicle", "nope"]) == 1
    assert "nope" in capsys.readouterr().err
    assert not (tmp_path / "p.fmu").exists()


def test_without_the_extra_export_fmu_names_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "pythonfmu", None)  # import pythonfmu now fails
    assert main(["export-fmu", "--plant", str(tmp_path / "p.fmu")]) == 1
    err = capsys.readouterr().err
    assert 'pip install "espsim[fmi]"' in err and "pythonfmu" in err
