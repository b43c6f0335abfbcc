"""TCS (ecu/tcs.py) in a closed loop on the plant without the bus (issue 14 §5).

The TCS runs every 10 ms on a :class:`PlantSimulation`; its wheel speeds are the plant's
``omega × R`` and its reference speed is the plant's true vx. The true speed is acceptable for
this unit-level test only: the vehicle-speed estimator is separate work. Its brake targets go
to ``PlantSimulation.request`` and its torque reduction, at the 0.5 % resolution of
``EngReq_TorqueReduction``, to ``PlantSimulation.engine_request`` (the EMS obeys it with the
engine's torque lag). The driver presses the accelerator to 100 % in 0.1 s at t = 0 from
standstill, steering straight; slip is the launch scenario's (ω·R − vx)/max(vx, 0.5 m/s) of the
driven wheels, measured after the first 0.5 s.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import pytest

from espsim.ecu.calibration import Traction, load_calibration
from espsim.ecu.tcs import SpeedTracker, TractionControl
from espsim.plant.driver import DriverInput, SplitMu
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import load_vehicle

CYCLE_S = 0.01
DURATION_S = 4.0
SLIP_FROM_S = 0.5
SLIP_FLOOR_MPS = 0.5
SLIP_LIMIT = 0.15
FRONT = (0, 1)


@dataclass(frozen=True)
class Launch:
    speed_mps: float
    """vx after 4 s, m/s."""
    distance_m: float
    slip_max: float
    """Largest driven-wheel slip after the first 0.5 s."""
    reduction_max_pct: float
    pressure_max_bar: tuple[float, float, float, float]
    heading_deg: float


def throttle(t: float) -> float:
    return 100.0 * min(1.0, t / 0.1)


def launch(mu: float, with_tcs: bool, split: tuple[float, float] | None = None) -> Launch:
    vehicle = load_vehicle("sedan").with_mu(mu)
    friction = SplitMu(*split) if split is not None else (lambda t: None)
    sim = PlantSimulation(
        vehicle, DriverInput("tcs", 0.0, DURATION_S, mu=friction, throttle_pct=throttle)
    )
    radius = vehicle.body.wheel_radius_m
    traction = TractionControl(load_calibration("sedan").tcs)
    slip_max = reduction_max = 0.0
    peaks = [0.0, 0.0, 0.0, 0.0]
    while sim.t < DURATION_S - 1e-9:
        s = sim.state
        speeds = (
            s.omega[0] * radius,
            s.omega[1] * radius,
            s.omega[2] * radius,
            s.omega[3] * radius,
        )
        if with_tcs:
            command = traction.step(CYCLE_S, speeds, s.vx, sim.master_cylinder_bar())
            sim.request(sim.t, command.controlled, command.targets_bar)
            reduction = round(2.0 * command.torque_reduction_pct) / 2.0
            sim.engine_request(sim.t, reduction > 0.0, reduction)
            reduction_max = max(reduction_max, reduction)
        if sim.t >= SLIP_FROM_S - 1e-9:
            floor = max(s.vx, SLIP_FLOOR_MPS)
            slip_max = max(slip_max, *((speeds[i] - s.vx) / floor for i in FRONT))
        peaks = [max(p, q) for p, q in zip(peaks, sim.pressures, strict=True)]
        sim.advance_to(sim.t + CYCLE_S)
    s = sim.state
    return Launch(
        s.vx,
        math.hypot(s.x, s.y),
        slip_max,
        reduction_max,
        (peaks[0], peaks[1], peaks[2], peaks[3]),
        math.degrees(s.psi),
    )


def test_the_packaged_sedan_drives_the_front_axle() -> None:
    assert load_calibration("sedan").tcs.driven_axle == "front"  # FWD as plant/vehicles/sedan
    assert load_calibration("article").tcs.driven_axle == "rear"


def test_low_mu_launch_keeps_the_slip_and_accelerates_faster() -> None:
    with_tcs, without = launch(0.2, True), launch(0.2, False)
    assert with_tcs.slip_max <= SLIP_LIMIT, with_tcs
    assert with_tcs.speed_mps > without.speed_mps, (with_tcs, without)
    assert with_tcs.reduction_max_pct > 50.0, with_tcs  # through the engine ...
    front = with_tcs.pressure_max_bar[:2]  # ... and, past the engine's limit (the converter's
    assert front[0] == front[1], with_tcs  # creep), a brake on both driven wheels alike
    assert max(with_tcs.pressure_max_bar[2:]) == 0.0, with_tcs
    assert without.slip_max > 1.0, without  # TCS off: the wheels spin


def test_split_mu_launch_brakes_the_spinning_wheel() -> None:
    split = (0.9, 0.2)  # FL and RL on 0.9, FR and RR on 0.2
    with_tcs, without = launch(0.9, True, split), launch(0.9, False, split)
    assert with_tcs.slip_max <= SLIP_LIMIT, with_tcs
    assert with_tcs.speed_mps > without.speed_mps, (with_tcs, without)
    assert with_tcs.pressure_max_bar[1] > 10.0, with_tcs  # the low-μ front wheel is braked
    assert with_tcs.pressure_max_bar[0] == 0.0, with_tcs  # the gripping one is not
    assert with_tcs.reduction_max_pct > 0.0, with_tcs
    assert without.slip_max > 1.0, without


def test_a_single_spinning_wheel_is_braked_and_the_driver_overrides() -> None:
    traction = TractionControl(Traction())
    traction.step(CYCLE_S, (5.0, 5.0, 5.0, 5.0), 5.0, 0.0)
    command = traction.step(CYCLE_S, (5.0, 7.0, 5.0, 5.0), 5.0, 0.0)  # FR 40 % above
    assert command.controlled == (False, True, False, False)
    assert command.targets_bar[1] > 0.0
    assert command.torque_reduction_pct == 0.0  # the braked wheel's excess is not the engine's
    command = traction.step(CYCLE_S, (5.0, 7.0, 5.0, 5.0), 5.0, 20.0)  # the driver brakes
    assert command == ((False,) * 4, (20.0,) * 4, 0.0)


def test_both_driven_wheels_spinning_cut_the_torque_at_once() -> None:
    # raw speeds: the steps below are the controller's input as they are (the trackers would
    # smooth a 1 m/s jump over a few cycles, see the tracker's test)
    traction = TractionControl(Traction(wheel_speed_filter_s=0.0, free_speed_filter_s=0.0))
    command = traction.step(CYCLE_S, (1.0, 1.0, 0.0, 0.0), 0.0, 0.0)  # standstill: v_min
    assert traction.slips[0] == pytest.approx(2.0)
    assert command.torque_reduction_pct == Traction().max_reduction_pct
    # the engine's cut is at its limit and they still spin: the axle brake, on both alike
    assert command.controlled == (True, True, False, False)
    assert command.targets_bar[0] == command.targets_bar[1] > 0.0
    grip = (0.0, 0.0, 0.0, 0.0)  # grip again: the cut is kept and given back slowly
    cuts = [traction.step(CYCLE_S, grip, 0.0, 0.0).torque_reduction_pct for _ in range(20)]
    assert 0.0 < cuts[-1] < Traction().max_reduction_pct, cuts
    assert all(b <= a for a, b in itertools.pairwise(cuts)), cuts


def test_the_tcs_section_is_optional() -> None:
    assert load_calibration("sedan").tcs == Traction()  # the packaged section: the defaults


def test_the_speed_tracker_smooths_noise_and_follows_a_ramp_without_lag() -> None:
    import random

    rng = random.Random(7)
    tracker, dt, slope = SpeedTracker(0.1), CYCLE_S, 2.0  # a car at 2 m/s²
    raw_errors, errors = [], []
    for k in range(300):
        true = 1.0 + slope * k * dt
        measured = true + rng.gauss(0.0, 0.028)  # 0.1 km/h, the sedan's wheel-speed noise
        estimate = tracker.update(dt, measured)
        if k >= 100:  # settled
            raw_errors.append(measured - true)
            errors.append(estimate - true)
    rms = math.sqrt(sum(e * e for e in errors) / len(errors))
    raw_rms = math.sqrt(sum(e * e for e in raw_errors) / len(raw_errors))
    assert rms < 0.5 * raw_rms, (rms, raw_rms)
    assert abs(sum(errors) / len(errors)) < 0.01  # no lag on the ramp (a low-pass: 0.2 m/s)
    assert tracker.rate == pytest.approx(slope, abs=0.5)
    off = SpeedTracker(0.0)
    assert off.update(dt, 3.0) == 3.0 and off.update(dt, 5.0) == 5.0  # 0: the raw speed
