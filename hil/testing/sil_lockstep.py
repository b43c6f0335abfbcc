"""The SIL in lockstep: plant, gateway with faults, ECU and recorder in this process, 1 ms steps.

The plant and the ECU sit on two channels joined by a gateway that carries the fault injector
(:class:`~espsim.hil.loop.rig.LockstepRig`); the test's own bus and the recorder sit on the
ECU's side. Time is simulated: deterministic, and as fast as the machine runs.
"""

from __future__ import annotations

from collections.abc import Callable

from espsim.ecu.diagnostics import DtcMemory
from espsim.ecu.node import EcuNode
from espsim.hil.fmi.node import FmuEcuNode
from espsim.hil.loop.rig import LockstepRig, resolve
from espsim.hil.scenarios.scenario import Scenario
from espsim.hil.testing.sil import RigParts, SilConfig
from espsim.plant.node import PlantNode
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import Vehicle

STEP_S = 0.001


class LockstepSilRig(RigParts):
    """A :class:`~espsim.hil.testing.sil.SilRig` on a :class:`LockstepRig`, built on start."""

    def __init__(self, config: SilConfig, channel: str | None = None) -> None:
        super().__init__(config, channel)
        self.plant: PlantNode | None = None
        self.ecu: EcuNode | FmuEcuNode | None = None
        self._rig: LockstepRig | None = None

    @property
    def vehicle(self) -> Vehicle | None:
        return self._rig.setup.vehicle if self._rig is not None else None

    @property
    def scenario(self) -> Scenario | None:
        return self._rig.setup.scenario if self._rig is not None else None

    @property
    def sim(self) -> PlantSimulation | None:
        return self._rig.sim if self._rig is not None else None

    def start(self) -> None:
        if self._rig is not None:
            return
        cfg = self.config
        setup = resolve(
            cfg.scenario,
            cfg.vehicle,
            cfg.calibration,
            mu=cfg.mu,
            esp=cfg.esp,
            seed=cfg.seed,
            driver=cfg.driver,
            ecu=cfg.ecu,
            auth_key=cfg.auth_key,
        )
        rig = LockstepRig(
            setup,
            bus="virtual",
            channel=self.channel,
            codec=self.codec,
            trace=self.trace,
            truth=False,
            gateway_rules=[self.injector],
            sources=[self.injector.tick],
            test_bus=True,
        )
        self._rig = rig
        self.plant, self.ecu, self.gateway, self.can_bus = (
            rig.plant,
            rig.ecu,
            rig.gateway,
            rig.can_bus,
        )

    def stop(self) -> None:
        if self._rig is not None:
            self._rig.close()
        self._rig = None

    def leftovers(self) -> list[str]:
        return []

    @property
    def now(self) -> float:
        return self._rig.now if self._rig is not None else 0.0

    def run(self, seconds: float) -> float:
        self.start()
        assert self._rig is not None
        return self._rig.run(seconds)

    def run_until(
        self, condition: Callable[[], bool], within: float, step: float | None = None
    ) -> bool:
        self.start()
        step = STEP_S if step is None else step
        deadline = self.now + within
        while True:
            if condition():
                return True
            if self.now >= deadline - 1e-9:
                return False
            self.run(step)

    def dtc_memory(self) -> DtcMemory | None:
        self.start()
        assert self.ecu is not None
        dtcs = getattr(self.ecu.esp, "dtcs", None)
        return dtcs if isinstance(dtcs, DtcMemory) else None

    def read_dtcs(self) -> list[tuple[str, int]] | None:
        return None  # the memory is in this process: dtc_memory
