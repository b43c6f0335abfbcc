"""Side-slip angle at the limit: a kinematic integration blended with a linear bicycle
observer by a confidence weight. Pure; one call per ECU cycle (limit.md, "Kinematic side slip").

Kinematic part (ISO 8855, x forward, y left): v̇y = ay − vx·r, with ay the *measured* lateral
specific force. It holds at any tire force, so it carries β through saturation and spins, but
it integrates every sensor error: on a road banked by φ the accelerometer also reads
g·sin φ, which this part takes for lateral acceleration (β drifts by ≈ g·sin φ / vx per
second while it is trusted); a gyro or accelerometer bias drifts it the same way.

Model part: the linear bicycle with the measured yaw rate and ay solved for vy (no
integration, no drift): m·ay = Cf·αf + Cr·αr, αf = δ − (vy + a·r)/vx, αr = −(vy − b·r)/vx, so
vy_lin = (Cf·δ·vx − (Cf·a − Cr·b)·r − m·ay·vx) / (Cf + Cr). Right while the tires are linear,
wrong (too small) once they saturate.

Blend rule: v̇y = ay − vx·r + k·(vy_lin − vy) with k = ``K_MODEL``·(1 − w). The
confidence in the kinematics w grows with the use of the friction:
w = clip((|ay|/(μ·g) − ``W_START``) / (``W_FULL`` − ``W_START``), 0, 1), μ the friction
estimate (or, larger of the three, the share of the estimated β in ``SLIDE_START`` …
``SLIDE_FULL``, or of |vx·r − ay| in ``DRIFT_START`` … ``DRIFT_FULL``: a car whose yaw rate
no longer matches its lateral acceleration is sliding, whatever μ says); below ``W_START`` of
the limit the model holds β (k = 4 /s: it pulls the estimate
onto vy_lin within ≈ 0.25 s), above ``W_FULL`` only the kinematics count. Drift control:
whenever the car is below ``W_FULL`` of the limit the model pulls the estimate back, so a
sensor bias builds up only while the car stays at the limit; |β| is limited to ``BETA_MAX``;
below ``MIN_SPEED`` the state is 0. No leak towards the model at the limit: in a skid the
linear model is far off (a leak of 0.02 /s raised the sedan's maximum error in the sine with
dwell from 2.1° to 4.7°). vx comes from the caller (the reference speed: free-rolling
wheels measure the body's vx even in a spin).

Units: m/s, m/s², rad, rad/s, s.
"""

from __future__ import annotations

import math

from espsim.dbc.units import GRAVITY
from espsim.ecu.model import Bicycle

K_MODEL = 4.0
"""1/s: pull onto the linear model when the kinematics are not trusted (w = 0)."""
W_START = 0.5
"""share of μ·g in |ay| where the kinematics start to be trusted."""
W_FULL = 0.8
"""share of μ·g in |ay| from which only the kinematics (and the leak) count."""
SLIDE_START = math.tan(math.radians(3.0))
"""tan β from which the car is taken as sliding, whatever the friction estimate says."""
SLIDE_FULL = math.tan(math.radians(5.0))
"""tan β from which only the kinematics count (with ``W_FULL``, the larger weight wins)."""
DRIFT_START = 1.0
"""m/s²: |vx·r − ay| (= vx·|β̇|) from which the car is taken as drifting: its yaw rate no longer
matches the lateral acceleration, as on a road whose friction dropped under a turning car (the
friction estimate still high, |ay| far below it). Above a bank's g·sin 3° = 0.5 m/s²."""
DRIFT_FULL = 1.5
"""m/s²: from here on only the kinematics count."""
BETA_MAX = math.radians(60.0)
"""rad: the estimate's bound."""
MIN_SPEED = 3.0
"""m/s: below this β is 0 (the direction of travel is not observable)."""


class SideSlipEstimator:
    """β from ay, r, δ and vx: kinematic at the limit, linear model in the linear range."""

    def __init__(self, model: Bicycle) -> None:
        self.model = model
        self.vy = 0.0
        """m/s"""
        self.weight = 0.0
        """the last cycle's confidence w in the kinematics, 0…1"""

    def reset(self) -> None:
        self.vy = 0.0
        self.weight = 0.0

    def linear_vy(self, vx: float, delta: float, yaw_rate: float, ay: float) -> float:
        """vy of the linear bicycle that produces the measured ay at r and δ, m/s."""
        m = self.model
        cf, cr = m.cf, m.cr
        return (cf * delta * vx - (cf * m.a - cr * m.b) * yaw_rate - m.mass * ay * vx) / (cf + cr)

    def step(
        self, dt: float, vx: float, delta: float, yaw_rate: float, ay: float, mu: float = 1.0
    ) -> float:
        """One cycle of ``dt`` s: β = atan2(vy, vx), rad."""
        if vx < MIN_SPEED:
            self.reset()
            return 0.0
        limit = max(mu, 0.05) * GRAVITY
        w = min(1.0, max(0.0, (abs(ay) / limit - W_START) / (W_FULL - W_START)))
        beta_now = abs(self.vy) / vx
        w = max(w, min(1.0, max(0.0, (beta_now - SLIDE_START) / (SLIDE_FULL - SLIDE_START))))
        drift = abs(vx * yaw_rate - ay)  # = vx·|β̇|: the car's course and heading part
        w = max(w, min(1.0, max(0.0, (drift - DRIFT_START) / (DRIFT_FULL - DRIFT_START))))
        self.weight = w
        k = K_MODEL * (1.0 - w)
        vy_lin = self.linear_vy(vx, delta, yaw_rate, ay)
        vy = self.vy + (ay - vx * yaw_rate) * dt
        vy += (vy_lin - vy) * min(1.0, k * dt)
        bound = vx * math.tan(BETA_MAX)
        self.vy = min(bound, max(-bound, vy))
        return math.atan2(self.vy, vx)
