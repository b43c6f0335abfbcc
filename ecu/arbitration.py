"""Arbitration: the ESC's, ABS's and TCS's wishes → one per-wheel request and one engine
torque request. Pure; pressures in bar (FL FR RL RR), torque reduction in %.

Per wheel:

1. ESC and TCS *add* pressure: the ESC's own pressure on top of the driver's
   (``max(master, esc)``: :func:`~espsim.ecu.allocation.brake_request`), the TCS's target on
   a spinning driven wheel; where both want a wheel, the higher target wins.
2. ABS *limits* it: on a wheel the ABS controls, the target is the lower of the above (the
   driver's pressure where no other function wants the wheel) and the ABS's target, so no
   function can lock a wheel the ABS holds at its slip limit.
3. While the driver brakes, the ESC's pressure on one wheel of an axle is its yaw moment as
   a pressure *difference* (the ESC designs it against unbraked wheels): the other wheel of the
   axle, if the ESC does not want it too, is lowered to ``target − esc`` (at least 0), where
   ``target`` is the ESC's wheel after the ABS limit. Without this the driver's pressure on both
   wheels would swallow the moment (``max(master, esc)`` adds only what exceeds the driver);
   with it the ESC works by releasing the inner wheel, as it must when the ABS already holds
   the outer one at its slip limit (braking in a turn).
4. A wheel nobody wants is left to the driver (not controlled, target 0).

Engine: the larger of the ESC's and the TCS's torque reductions.
"""

from __future__ import annotations

from typing import NamedTuple

from espsim.ecu.allocation import NO_WHEEL, ZERO4, Flags, Wheels, brake_request, driver_pressure


class WheelWish(NamedTuple):
    """One function's per-wheel wish: which wheels it controls and their targets, bar."""

    controlled: Flags
    targets_bar: Wheels


class Request(NamedTuple):
    """What the ECU sends: the controlled wheels, their target pressures (bar, 0 where not
    controlled) and the engine-torque reduction (% of the driver's torque)."""

    controlled: Flags
    targets_bar: Wheels
    torque_reduction_pct: float


NOTHING = WheelWish(NO_WHEEL, ZERO4)
AXLE_PAIRS = ((0, 1), (1, 0), (2, 3), (3, 2))
"""(wheel, the other wheel of its axle), FL FR RL RR indexes."""


def arbitrate(
    esc_bar: Wheels,
    master_bar: float | None,
    anti_lock: WheelWish = NOTHING,
    traction: WheelWish = NOTHING,
    esc_torque_pct: float = 0.0,
    tcs_torque_pct: float = 0.0,
) -> Request:
    """One request from the functions' wishes (see the module docstring for the rules).

    ``esc_bar``: the ESC's own pressure per wheel (> 0: it wants the wheel); ``master_bar``
    None or below :data:`~espsim.ecu.allocation.DRIVER_BRAKING_BAR`: the driver is not braking.
    """
    torque = max(esc_torque_pct, tcs_torque_pct)
    if esc_bar == ZERO4 and anti_lock.controlled == NO_WHEEL and traction.controlled == NO_WHEEL:
        return Request(NO_WHEEL, ZERO4, torque)
    m = driver_pressure(master_bar)
    esc_controlled, esc_targets = brake_request(esc_bar, master_bar)
    controlled = [False, False, False, False]
    targets = [0.0, 0.0, 0.0, 0.0]
    for i in range(4):
        wanted = esc_controlled[i]
        target = esc_targets[i] if wanted else m
        if traction.controlled[i]:
            target = max(target, traction.targets_bar[i]) if wanted else traction.targets_bar[i]
            wanted = True
        if anti_lock.controlled[i]:
            target = min(target, anti_lock.targets_bar[i])
            wanted = True
        if wanted:
            controlled[i] = True
            targets[i] = target
    if m > 0.0:
        for i, j in AXLE_PAIRS:
            if esc_bar[i] > 0.0 and esc_bar[j] <= 0.0:
                release = max(0.0, targets[i] - esc_bar[i])
                if not controlled[j] or targets[j] > release:
                    controlled[j] = True
                    targets[j] = release
    return Request(
        (controlled[0], controlled[1], controlled[2], controlled[3]),
        (targets[0], targets[1], targets[2], targets[3]),
        torque,
    )
