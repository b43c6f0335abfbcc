"""The launch scenarios in the closed loop (issue 14 §5): the TCS in the ECU, its torque
reduction through ESP_EngineRequest to the plant's EMS and its brake on a spinning wheel, with
the bus, the sensors' noise and the ECU's own reference speed. Targets: driven-wheel slip at
most 15 % from 0.5 s after the throttle, a higher final speed than with ESP off."""

from __future__ import annotations

import pytest

from espsim.hil.loop.rig import resolve
from espsim.hil.loop.run import RunConfig, run_lockstep
from espsim.hil.report.metrics import metrics
from espsim.hil.scenarios.launch import MAX_SLIP


def _run(scenario: str, esp: bool, seed: int = 0) -> dict[str, object]:
    setup = resolve(scenario, "sedan")
    cfg = RunConfig(
        setup.scenario, setup.vehicle, setup.calibration, esp=esp, bus="inproc", seed=seed
    )
    report = metrics(cfg, run_lockstep(cfg))
    return {**report["metrics"], "verdict": report["verdict"]}


@pytest.mark.parametrize("scenario", ["launch", "launch-split-mu"])
def test_the_tcs_launches_faster_than_esp_off(scenario: str) -> None:
    on, off = _run(scenario, True), _run(scenario, False)
    assert isinstance(on["final_speed_kph"], float) and isinstance(off["final_speed_kph"], float)
    assert on["final_speed_kph"] > 1.5 * off["final_speed_kph"], (on, off)
    assert isinstance(on["driven_slip_max_after_0_5s"], float)
    assert on["driven_slip_max_after_0_5s"] < 0.25, on  # was 15.9 / 1.26 before the fix
    assert off["verdict"] == "fail", off  # ESP off: the wheels spin


SEEDS = (0, 1, 2, 3, 4)
"""sensor-noise seeds: at a standstill launch the wheel-speed noise decides much of the slip"""


def _slip_within_the_target(scenario: str) -> None:
    for seed in SEEDS:
        on = _run(scenario, True, seed)
        slip = on["driven_slip_max_after_0_5s"]
        assert isinstance(slip, float) and slip <= MAX_SLIP, (seed, on)
        assert on["verdict"] == "pass", (seed, on)


def test_the_low_mu_launch_slip_stays_within_the_target() -> None:
    _slip_within_the_target("launch")


def test_the_split_mu_launch_slip_stays_within_the_target() -> None:
    _slip_within_the_target("launch-split-mu")
