"""When the ESC brakes and when it must not (issue 14 §3), in the closed loop (lockstep, sedan):
it exits within 1 s once the car is stable and the driver steers straight, and it stays out
of a steady 0.5 g circle on a dry road."""

from __future__ import annotations

import math

from espsim.ecu.esp import EspOutputs, EspState
from espsim.hil.loop.rig import LockstepRig, resolve
from espsim.hil.loop.run import RunConfig

EXIT_WITHIN_S = 1.0


def _run(scenario: str) -> tuple[list[tuple[float, EspOutputs, float, float]], RunConfig]:
    """Every ECU cycle: (time, outputs, true yaw rate rad/s, true ay m/s²)."""
    setup = resolve(scenario, "sedan")
    cfg = RunConfig(setup.scenario, setup.vehicle, setup.calibration, bus="inproc")
    rows: list[tuple[float, EspOutputs, float, float]] = []
    with LockstepRig(cfg, bus="inproc") as rig:
        assert rig.ecu is not None
        sim = rig.sim
        rig.ecu.on_cycle = lambda now, out: rows.append((now, out, sim.state.r, sim.state.ay))
        rig.run(cfg.duration)
    return rows, cfg


def test_the_esc_exits_within_a_second_once_the_car_is_stable_and_straight() -> None:
    rows, cfg = _run("sine-with-dwell")
    p = cfg.scenario.params
    end_of_steer = p.start_s + 1.0 / p.frequency_hz + p.dwell_s  # 1.5 periods with the dwell
    intervened = [t for t, out, _, _ in rows if out.state is EspState.INTERVENING]
    assert intervened, "the 6.5 A sine with dwell must make the ESC brake"
    # stable: from here on the true yaw rate stays within the exit threshold (1.5 deg/s)
    exit_rad_s = math.radians(1.5)
    stable_from = max(
        (t for t, _, r, _ in rows if t >= end_of_steer and abs(r) >= exit_rad_s),
        default=end_of_steer,
    )
    late = [t for t in intervened if t > stable_from + EXIT_WITHIN_S]
    assert not late, (stable_from, late[:3])
    assert all(out.targets_bar == (0.0,) * 4 for t, out, _, _ in rows if t > stable_from + 1.0)


def test_no_intervention_in_a_steady_half_g_circle() -> None:
    """``braking-in-turn`` drives a 100 m circle at 80 km/h (0.5 g) for 6 s before the brake."""
    rows, cfg = _run("braking-in-turn")
    brake_s = cfg.scenario.params.brake_start_s
    steady = [(t, out, ay) for t, out, _, ay in rows if 1.0 <= t < brake_s]
    assert max(abs(ay) for _, _, ay in steady) > 0.45 * 9.81  # it really is a 0.5 g turn
    assert {out.state for _, out, _ in steady} == {EspState.READY}
    assert not any(out.request_active for _, out, _ in steady)
    assert max(out.torque_reduction_pct for _, out, _ in steady) == 0.0
