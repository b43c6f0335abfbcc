"""Sensor models: delay, bias, seeded noise, saturation and quantisation. Pure (time passed in)."""

from __future__ import annotations

import math
import random
from collections import deque

from espsim.dbc.units import round_half_even
from espsim.plant.vehicle import SensorError

TWO_PI = 2.0 * math.pi


class Sensor:
    """One measured signal.

    ``measure(now, true)`` returns what the sensor reports at ``now``: the true value from
    ``latency_s`` ago, plus bias and Gaussian noise (from its own seeded generator), saturated
    to [low, high] and rounded to ``resolution`` (the DBC signal's factor); a true value below
    ``min_reading`` in magnitude reads 0.

    A delayed sensor reports the newest true value it has seen that is at least ``latency_s``
    old: :meth:`observe` it at every simulation step (the plant node does), so the delay is the
    configured one to the step (5 ms stays 5 ms), not rounded up to the frame period.
    """

    def __init__(
        self,
        error: SensorError,
        resolution: float,
        low: float,
        high: float,
        seed: str,
    ) -> None:
        self.error = error
        self.resolution = resolution
        self.low = low
        self.high = high
        self._rng = random.Random(seed)  # a str seed is hashed with SHA-512: reproducible
        self._gauss_next: float | None = None
        """The second normal deviate of the last pair (``random.Random.gauss``'s cache)."""
        self._history: deque[tuple[float, float]] = deque()

    @property
    def delayed(self) -> bool:
        """True when the sensor has a latency (and wants :meth:`observe` at every step)."""
        return self.error.latency_s > 0.0

    def observe(self, now: float, true_value: float) -> None:
        """Remember the true value at ``now`` (s) for a delayed report; once per time."""
        history = self._history
        if not history or history[-1][0] < now:
            history.append((now, true_value))

    def measure(self, now: float, true_value: float) -> float:
        error = self.error
        value = true_value
        if error.latency_s > 0.0:
            history = self._history
            self.observe(now, true_value)
            due = now - error.latency_s
            # keep the newest sample that is at least `latency` old at the front
            while len(history) > 1 and history[1][0] <= due + 1e-12:
                history.popleft()
            value = history[0][1]
        if abs(value) < error.min_reading:  # nothing to sense: no pulses, no noise
            return 0.0
        value += error.bias
        if error.noise_std > 0.0:
            value += self._gauss(error.noise_std)
        value = min(max(value, self.low), self.high)
        res = self.resolution
        return round_half_even(value / res) * res

    def _gauss(self, sigma: float) -> float:
        """``self._rng.gauss(0.0, sigma)`` to the bit, compiled: CPython's Box-Muller pair
        (the second deviate kept for the next call), without the interpreted call (4 % of a
        compiled lockstep run)."""
        z = self._gauss_next
        if z is None:
            rand = self._rng.random
            x2pi = rand() * TWO_PI
            g2rad = math.sqrt(-2.0 * math.log(1.0 - rand()))
            z = math.cos(x2pi) * g2rad
            self._gauss_next = math.sin(x2pi) * g2rad
        else:
            self._gauss_next = None
        return 0.0 + z * sigma  # mu + z * sigma with mu = 0: -0.0 becomes 0.0, as there
