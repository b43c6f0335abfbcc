"""The project's closed loop (:class:`~espsim.hil.testing.sil.Sil`) with the traces the ECU tests
look at."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

from espsim.ecu.calibration import Calibration
from espsim.ecu.esp import EspOutputs
from espsim.hil.bus.gateway import Rule
from espsim.hil.testing.sil import Sil, SilConfig
from espsim.plant.driver import DriverInput
from espsim.plant.models import Inputs, VehicleState
from espsim.plant.vehicle import Vehicle


@dataclass
class Trace:
    t: list[float] = field(default_factory=list)
    beta: list[float] = field(default_factory=list)
    r: list[float] = field(default_factory=list)
    ay: list[float] = field(default_factory=list)
    brake_max: list[float] = field(default_factory=list)
    ecu_t: list[float] = field(default_factory=list)
    ecu: list[EspOutputs] = field(default_factory=list)
    beta_hat: list[float] = field(default_factory=list)


@dataclass
class Rig:
    sil: Sil
    trace: Trace

    @property
    def plant(self):  # type: ignore[no-untyped-def]
        return self.sil.plant

    @property
    def ecu(self):  # type: ignore[no-untyped-def]
        return self.sil.ecu

    @property
    def gateway(self):  # type: ignore[no-untyped-def]
        return self.sil.gateway

    @property
    def runner(self) -> Sil:
        return self.sil  # .run(seconds)


@contextmanager
def closed_loop(
    vehicle: Vehicle,
    driver: DriverInput,
    calibration: Calibration | str = "article",
    enabled: bool = True,
    seed: int = 1,
    to_ecu: tuple[Rule, ...] = (),
) -> Iterator[Rig]:
    config = SilConfig(
        vehicle=vehicle, calibration=calibration, esp=enabled, seed=seed, driver=driver
    )
    with Sil(config) as sil:
        assert sil.gateway is not None and sil.ecu is not None
        sil.gateway.rules_ab[:0] = list(to_ecu)
        trace = Trace()

        def on_step(t: float, s: VehicleState, u: Inputs) -> None:
            trace.t.append(t)
            trace.beta.append(s.side_slip)
            trace.r.append(s.r)
            trace.ay.append(s.ay)
            trace.brake_max.append(max(u.brake_bar))

        sil.sim.on_step = on_step
        ecu = sil.ecu

        def on_cycle(now: float, out: EspOutputs) -> None:
            trace.ecu_t.append(now)
            trace.ecu.append(out)
            trace.beta_hat.append(ecu.esp.estimate.beta)

        ecu.on_cycle = on_cycle
        yield Rig(sil, trace)
