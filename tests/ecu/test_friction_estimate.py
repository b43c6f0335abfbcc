"""The friction estimate follows a μ jump 0.9 → 0.3 under a turning car within 0.5 s
(issue 14 §2), in the closed loop (lockstep, the packaged ``mu-jump`` scenario, sedan)."""

from __future__ import annotations

import pytest

from espsim.dbc.units import GRAVITY
from espsim.ecu.calibration import load_calibration
from espsim.ecu.estimates import FrictionEstimate
from espsim.hil.loop.rig import LockstepRig, resolve
from espsim.hil.loop.run import RunConfig

FOLLOW_S = 0.5
TOLERANCE = 0.05
"""how close to the road's new friction the estimate must be FOLLOW_S after the change"""


def _mu_trace(esp: bool = True) -> tuple[list[tuple[float, float]], float, float]:
    setup = resolve("mu-jump", "sedan")
    cfg = RunConfig(setup.scenario, setup.vehicle, setup.calibration, esp=esp, bus="inproc")
    trace: list[tuple[float, float]] = []
    with LockstepRig(cfg, bus="inproc") as rig:
        assert rig.ecu is not None
        rig.ecu.on_cycle = lambda now, out: trace.append((now, out.mu))
        rig.run(cfg.duration)
    p = setup.scenario.params
    return trace, p.at_s, p.mu_after


def test_the_friction_estimate_follows_a_drop_within_half_a_second() -> None:
    trace, at_s, mu_after = _mu_trace()
    before = [mu for t, mu in trace if at_s - 0.5 <= t < at_s]
    assert min(before) > mu_after + 0.2  # the car showed more friction before the change
    at = [mu for t, mu in trace if at_s + FOLLOW_S - 0.005 <= t <= at_s + FOLLOW_S + 0.005]
    assert at and abs(at[0] - mu_after) <= TOLERANCE, at
    late = [mu for t, mu in trace if t >= at_s + FOLLOW_S]
    assert max(late) <= mu_after + 2 * TOLERANCE  # and stays there while the car turns


def test_within_the_limit_the_estimate_only_decays_slowly() -> None:
    """Without evidence of the limit the estimate keeps what the car showed (0.05 /s)."""
    cal = load_calibration("sedan").reference
    est = FrictionEstimate(cal)
    est.update(0.01, 8.0, 0.0)  # 0.82 g shown
    for _ in range(100):
        est.update(0.01, 2.0, 0.0)  # 1 s at 0.2 g, not at the limit
    assert est.mu == pytest.approx(8.0 / GRAVITY - 0.05, abs=1e-3)
    for _ in range(50):
        est.update(0.01, 2.0, 0.0, at_limit=True)  # 0.5 s at the limit at 0.2 g
    assert est.mu == pytest.approx(max(cal.mu, 2.0 / GRAVITY), abs=0.02)
