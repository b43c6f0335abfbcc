"""Fuzzing the plant's receive paths: the HCU (brake request intake → watchdog → hydraulics)
and the EMS (engine request intake → torque-request watchdog → drivetrain).

Every batch goes over an in-process python-can bus into :meth:`PlantNode.poll` (three frames
per 1 ms poll), the brake and engine requests weighted up, with a driver braking and on the
throttle at random levels. Properties: nothing raises; the requested pressures the HCU
obeys lie in the DBC range (0..250 bar) and the torque reduction in 0..100 %; the applied
wheel pressures stay within [0, the hydraulics' ``max_pressure_bar``]; the receiver accounts
for every frame offered.
"""

from __future__ import annotations

import math
import random
import time

import pytest
from fuzz_frames import BATCH, FRAMES_PER_PATH, FUZZ_SETTINGS, FrameSource, Tally, offered
from fuzz_frames import seeds as seed_values
from fuzz_frames import weights as kind_weights
from hypothesis import given

from espsim.dbc import Codec
from espsim.hil.loop.lockstep import virtual_buses
from espsim.plant import ems
from espsim.plant.driver import Constant, DriverInput
from espsim.plant.node import REQUEST, PlantNode
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import load_vehicle

pytestmark = pytest.mark.fuzz

CODEC = Codec()
VEHICLE = load_vehicle("article").with_mu(0.9)
NAMES = [REQUEST] * 6 + [ems.REQUEST] * 3 + [spec.name for spec in CODEC.network.messages]
_BRAKE = CODEC.network.message(REQUEST)
REQUEST_MAX = max(s.maximum for s in _BRAKE.signals if s.name.startswith("BrkReq_Pressure"))
REDUCTION_MAX = CODEC.network.message(ems.REQUEST).signal("EngReq_TorqueReduction").maximum


def _one_batch(seed: int, weights: list[int], tally: Tally) -> None:
    rng = random.Random(seed)
    frames = FrameSource(CODEC, NAMES, rng, weights).batch(BATCH, tally)
    p_max = VEHICLE.hydraulics.max_pressure_bar
    driver = DriverInput(
        "fuzz",
        rng.uniform(0.0, 40.0),
        1.0,
        brake_bar=Constant(rng.uniform(0.0, p_max), start_s=rng.uniform(0.0, 0.2)),
        throttle_pct=Constant(rng.uniform(0.0, 100.0)) if rng.random() < 0.5 else None,
    )
    with virtual_buses(2, kind="inproc") as (plant_bus, attacker):
        node = PlantNode(plant_bus, CODEC, PlantSimulation(VEHICLE, driver), seed=seed % 1000)
        sim = node.sim
        for i in range(0, len(frames), 3):
            for msg in frames[i : i + 3]:
                attacker.send(msg)
            node.poll(0.001 * (i // 3))
            watchdog = sim.watchdog
            assert all(0.0 <= p <= REQUEST_MAX for p in watchdog.requested), watchdog.requested
            assert all(0.0 <= p <= p_max and math.isfinite(p) for p in sim.pressures)
            assert 0.0 <= sim.torque_request.reduction_pct <= REDUCTION_MAX
            if any(watchdog.controlled):
                tally.see("brake request obeyed")
            if sim.torque_request.reduction_pct > 0.0:
                tally.see("torque reduction obeyed")
            while attacker.recv(0.0) is not None:  # the plant's sensor frames
                pass
        summary = node.summary()
        assert offered(summary["received"]) == len(frames)  # type: ignore[arg-type]
        tally.see("hcu releases", len(sim.watchdog.events))
        tally.see("ems timeouts", len(sim.torque_request.events))
    tally.examples += 1


TALLY = Tally()


@FUZZ_SETTINGS
@given(seed=seed_values, weights=kind_weights)
def _fuzz_plant(seed: int, weights: list[int]) -> None:
    _one_batch(seed, weights, TALLY)


def test_random_frames_never_break_the_hcu_or_the_ems_and_pressures_stay_in_limits() -> None:
    start = time.perf_counter()
    _fuzz_plant()
    wall = time.perf_counter() - start
    print(f"\nfuzz plant: {TALLY.frames} frames, {TALLY.examples} batches, {wall:.1f} s {TALLY}")
    assert TALLY.frames >= FRAMES_PER_PATH
    for what in ("brake request obeyed", "torque reduction obeyed", "hcu releases"):
        assert TALLY.seen.get(what, 0) > 0, what
