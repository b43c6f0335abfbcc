"""The plain-float Kalman filter against filterpy's KalmanFilter on the same inputs."""

from __future__ import annotations

import dataclasses
import math
import random

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from espsim.ecu.calibration import load_calibration
from espsim.ecu.estimator import LinearKalman, make_estimator
from espsim.ecu.kalman import Kalman2


def _random_mat(rng: random.Random, spd: bool = False) -> tuple[tuple[float, float], ...]:
    if spd:
        a, b, c = rng.uniform(0.1, 2), rng.uniform(-0.5, 0.5), rng.uniform(0.1, 2)
        return ((a * a + b * b, b * c), (b * c, c * c))
    return tuple(tuple(rng.uniform(-2, 2) for _ in range(2)) for _ in range(2))  # type: ignore[return-value]


@pytest.mark.parametrize("seed", range(20))
def test_predict_and_updates_match_filterpy(seed: int) -> None:
    rng = random.Random(seed)
    x0 = (rng.uniform(-1, 1), rng.uniform(-1, 1))
    p0 = _random_mat(rng, spd=True)
    ours = Kalman2(x0, p0)
    ref = KalmanFilter(dim_x=2, dim_z=2, dim_u=2)
    ref.x = np.array(x0).reshape(2, 1)
    ref.P = np.array(p0)
    for _ in range(30):
        f = _random_mat(rng)
        b = _random_mat(rng)
        u = (rng.uniform(-1, 1), rng.uniform(-1, 1))
        q = (rng.uniform(0, 0.1), rng.uniform(0, 0.1))
        ref.F, ref.B, ref.Q = np.array(f), np.array(b), np.diag(q)
        ref.predict(u=np.array(u).reshape(2, 1))
        bu = (b[0][0] * u[0] + b[0][1] * u[1], b[1][0] * u[0] + b[1][1] * u[1])
        ours.predict(f, bu, q)
        kind = rng.choice(("two", "one", "none"))
        if kind == "two":
            z = (rng.uniform(-1, 1), rng.uniform(-1, 1))
            h = _random_mat(rng)
            r = (rng.uniform(0.01, 1), rng.uniform(0.01, 1))
            ref.update(np.array(z).reshape(2, 1), R=np.diag(r), H=np.array(h))
            ours.update2(z, h, r)
        elif kind == "one":
            z1 = rng.uniform(-1, 1)
            h1 = (rng.uniform(-2, 2), rng.uniform(-2, 2))
            r1 = rng.uniform(0.01, 1)
            ref.update(np.array([[z1]]), R=np.array([[r1]]), H=np.array([h1]))
            ours.update1(z1, h1, r1)
        if kind != "none":
            y = ref.y
            nis = float((y.T @ np.linalg.solve(ref.S, y))[0, 0])
            assert ours.nis == pytest.approx(nis, rel=1e-9, abs=1e-12)
            assert np.allclose(np.array(ours.y).reshape(-1, 1), y, rtol=1e-9, atol=1e-12)
            assert np.allclose(np.array(ours.S), ref.S, rtol=1e-9, atol=1e-12)
        assert np.allclose(np.array(ours.x).reshape(2, 1), ref.x, rtol=1e-9, atol=1e-12)
        assert np.allclose(np.array(ours.P), ref.P, rtol=1e-9, atol=1e-12)


def test_estimator_backends_agree_over_a_manoeuvre() -> None:
    """Both backends of the ECU's filter, fed a sine-with-dwell-like input sequence with
    dropped measurements, give the same estimates to 1e-9."""
    cal = load_calibration("article")
    floats = LinearKalman(cal.vehicle, cal.estimator, backend="floats")
    reference = LinearKalman(cal.vehicle, cal.estimator, backend="filterpy")
    rng = random.Random(7)
    for k in range(600):
        t = k * 0.01
        delta = 0.05 * math.sin(2 * math.pi * 0.7 * t)
        vx = 25.0 - 2.0 * t + (1.0 if k < 5 else 0.0)
        yaw = (
            None
            if k % 37 == 0
            else 0.3 * math.sin(2 * math.pi * 0.7 * t - 0.3) + rng.gauss(0, 0.01)
        )
        ay = None if k % 23 == 0 else 5.0 * math.sin(2 * math.pi * 0.7 * t - 0.4)
        mz = 2000.0 * max(0.0, math.sin(t))
        a = floats.step(0.01, vx, delta, mz, yaw, ay, 0.8)
        b = reference.step(0.01, vx, delta, mz, yaw, ay, 0.8)
        for name in a._fields:
            assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-9, abs=1e-12), (
                k,
                name,
            )
    assert abs(a.r) > 0.0  # it did estimate something


def test_calibration_kind_selects_the_backend() -> None:
    cal = load_calibration("article")
    for kind, backend in (("kf", "floats"), ("kf-filterpy", "filterpy")):
        est = make_estimator(cal.vehicle, dataclasses.replace(cal.estimator, kind=kind))
        assert isinstance(est, LinearKalman) and est.backend == backend
    with pytest.raises(ValueError, match="backend"):
        LinearKalman(cal.vehicle, cal.estimator, backend="numba")
