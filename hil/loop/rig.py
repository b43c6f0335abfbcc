"""The one place that wires a plant and an ECU: every runner builds its nodes here.

``espsim run`` (lockstep and processes), the SIL fixture, ``espsim series``, ``espsim bench``
and the ``espsim plant`` / ``espsim ecu`` processes all take their parts from this module:

- :func:`resolve` turns what a user names (scenario, vehicle, calibration, friction) into a
  :class:`Setup`, with the one rule for the default calibration (:func:`default_calibration`);
- :func:`build_plant` and :func:`build_ecu` make the two nodes on a bus;
- :class:`LockstepRig` puts them on in-process buses with a stepped clock, either on one
  channel (``espsim run --lockstep``) or on two channels joined by a gateway that carries
  rules such as fault injection (the SIL fixture), with a recorder and a bus for a test.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import can

from espsim.dbc import Codec
from espsim.dbc.errors import ParameterError
from espsim.ecu.calibration import Calibration, available_calibrations, load_calibration
from espsim.ecu.plugins import ECUS, PluginError
from espsim.ecu.plugins import load as load_plugin
from espsim.ecu.plugins import reference as plugin_reference
from espsim.ecu.plugins import validate as validate_plugin
from espsim.hil.bus.gateway import Gateway, Rule, Source
from espsim.hil.fmi import EcuFmu
from espsim.hil.loop.lockstep import LockstepRunner, Node, open_lockstep_bus, unique_channel
from espsim.hil.report.recorder import Recorder
from espsim.hil.report.stream import StreamTrace
from espsim.hil.report.trace import Trace, TruthTrace
from espsim.hil.scenarios.scenario import Scenario, load_scenario, on_road
from espsim.plant.driver import DriverInput
from espsim.plant.node import PlantNode
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import Vehicle, load_vehicle

if TYPE_CHECKING:  # the ECU (numpy, scipy: 0.3 s) only where one is built, not for espsim plant
    from espsim.ecu.interface import EcuFactory
    from espsim.ecu.node import EcuNode
    from espsim.ecu.uds.config import UdsConfig
    from espsim.hil.fmi.node import FmuEcuNode

DEFAULT_ECU = "espsim"
"""The ECU algorithm of every runner when none is named: espsim's own ESP."""
EXTERNAL_ECU = "external"
"""``--ecu external``: espsim starts no ECU; one the user started on the bus is the ECU."""


def default_calibration(vehicle: Vehicle, source: str | None = None) -> str:
    """The calibration named like the vehicle: the one default of every runner. A clear error
    when the packaged calibrations have none of that name (naming ``source``, how the user
    named the vehicle)."""
    names = available_calibrations()
    if vehicle.name not in names:
        raise ParameterError(
            source or vehicle.name,
            "calibration",
            f"no calibration named {vehicle.name!r}; give --calibration "
            f"(SilConfig.calibration in a test): {', '.join(names)} or a file",
        )
    return vehicle.name


@dataclass(frozen=True)
class Setup:
    """What a rig runs: the scenario, the car on its road, the ECU's calibration."""

    scenario: Scenario
    vehicle: Vehicle
    calibration: Calibration
    esp: bool = True
    """The ESP function on (off: the ECU runs, reports ``Off`` and never brakes)."""
    seed: int = 0
    """Seeds every sensor's noise."""
    driver: DriverInput | None = None
    """Driver inputs instead of the scenario's own."""
    ecu: str | EcuFactory = DEFAULT_ECU
    """The ECU algorithm: a name (:mod:`espsim.ecu.plugins`: packaged, entry point or
    ``module:Class``) or the factory itself."""
    ecu_fmu: EcuFmu | None = None
    """An FMU as the ECU instead of ``ecu`` (``--ecu-fmu``, :mod:`espsim.hil.fmi`)."""
    auth_key: Path | None = None
    """The SecOC key file (``--auth-key``): the ECU authenticates its requests, the HCU and
    the EMS obey only verified ones (:mod:`espsim.dbc.secoc`). None: no authentication."""

    @property
    def ecu_name(self) -> str:
        """How the ECU algorithm is named in reports and for child processes."""
        return self.ecu if isinstance(self.ecu, str) else plugin_reference(self.ecu)

    def make_driver(self) -> DriverInput:
        return self.driver if self.driver is not None else self.scenario.driver(self.vehicle)


def resolve(
    scenario: str | Scenario,
    vehicle: str | Vehicle,
    calibration: str | Calibration | None = None,
    *,
    mu: float | None = None,
    esp: bool = True,
    seed: int = 0,
    driver: DriverInput | None = None,
    ecu: str | EcuFactory = DEFAULT_ECU,
    ecu_fmu: EcuFmu | None = None,
    auth_key: str | Path | None = None,
) -> Setup:
    """A :class:`Setup` from names, files or objects. The road friction is ``mu`` over the
    scenario's over the vehicle's own; the calibration defaults to the vehicle's name."""
    if isinstance(scenario, str):
        scenario = load_scenario(scenario)
    source = vehicle if isinstance(vehicle, str) else None
    if isinstance(vehicle, str):
        vehicle = load_vehicle(vehicle)
    scenario, vehicle = on_road(scenario, vehicle, mu)
    if not isinstance(calibration, Calibration):
        calibration = load_calibration(calibration or default_calibration(vehicle, source))
    if ecu != EXTERNAL_ECU:
        validate_plugin(ECUS, ecu)  # a clear error now, before any process starts
    if ecu_fmu is not None:
        ecu_fmu.check()
    if auth_key is not None:
        from espsim.dbc.secoc import load_key

        auth_key = Path(auth_key)
        load_key(auth_key)  # a clear error now, before any node or process starts
    return Setup(
        scenario,
        vehicle,
        calibration,
        esp=esp,
        seed=seed,
        driver=driver,
        ecu=ecu,
        ecu_fmu=ecu_fmu,
        auth_key=auth_key,
    )


@dataclass
class PlantSide:
    """The plant's simulation, its node on the bus and (optionally) its true states."""

    sim: PlantSimulation
    node: PlantNode
    truth: TruthTrace | None


def build_plant(
    vehicle: Vehicle,
    driver: DriverInput,
    bus: can.BusABC,
    codec: Codec,
    *,
    seed: int = 0,
    truth: bool = True,
    truth_until_s: float | None = None,
    auth_key: Path | None = None,
) -> PlantSide:
    """The plant node on ``bus``; with ``truth`` its every step is kept (up to
    ``truth_until_s`` s of simulated time, when given); with ``auth_key`` it obeys only
    authenticated requests."""
    sim = PlantSimulation(vehicle, driver)
    states = TruthTrace() if truth else None
    if states is not None:
        if truth_until_s is None:
            sim.on_step = states.step_hook(sim.steering_wheel_deg)
        else:
            end = truth_until_s + 1e-9

            def record(t: float, s: object, u: object) -> None:
                if t <= end:
                    states.record(t, s, u, sim.steering_wheel_deg())

            sim.on_step = record
    node = PlantNode(bus, codec, sim, seed=seed)
    if auth_key is not None:
        from espsim.dbc.secoc import SecOcReceiver

        node.authenticator = SecOcReceiver(codec.network, auth_key)
    return PlantSide(sim, node, states)


def build_ecu(
    calibration: Calibration,
    bus: can.BusABC,
    codec: Codec,
    *,
    esp: bool = True,
    sync_on: str | None = None,
    ecu: str | EcuFactory = DEFAULT_ECU,
    ecu_fmu: EcuFmu | None = None,
    auth_key: Path | None = None,
    uds: UdsConfig | None = None,
) -> EcuNode | FmuEcuNode:
    """The ECU node on ``bus``: the FMU ``ecu_fmu`` if given (:mod:`espsim.hil.fmi`), else
    the ECU algorithm ``ecu`` (espsim's ESP function by default) with ``calibration``; with
    ``auth_key`` it sends an authenticator after each secured request; ``uds`` configures
    espsim's ECU's UDS server (a DTC file: non-volatile memory)."""
    node: EcuNode | FmuEcuNode
    if ecu_fmu is not None:
        from espsim.hil.fmi.node import build_fmu_ecu

        node = build_fmu_ecu(ecu_fmu, bus, codec, esp=esp, sync_on=sync_on)
    else:
        from espsim.ecu.node import EcuNode

        factory = load_plugin(ECUS, ecu)
        try:
            node = EcuNode(
                bus, codec, calibration, enabled=esp, sync_on=sync_on, algorithm=factory, uds=uds
            )
        except Exception as exc:
            name = ecu if isinstance(ecu, str) else repr(ecu)
            raise PluginError(f"ECU {name!r} failed to start: {type(exc).__name__}: {exc}") from exc
    if auth_key is not None:
        from espsim.dbc.secoc import SecOcSender

        node.authenticator = SecOcSender(codec.network, auth_key)
    return node


class LockstepRig:
    """Plant, ECU and recorder on in-process python-can buses, stepped at 1 ms.

    Without ``gateway_rules`` the nodes share one channel (``espsim run --lockstep``). With
    them (even empty) the plant and the ECU sit on two channels joined by a :class:`Gateway`
    carrying the rules (``sources`` add frames on the ECU's side, e.g. a fault injector's);
    the recorder and ``test_bus`` sit on the ECU's side, so they see what the ECU sees.
    ``bus`` is ``"inproc"`` (espsim's copy-free bus) or ``"virtual"`` (python-can's).
    """

    def __init__(
        self,
        setup: Setup,
        *,
        bus: str = "inproc",
        channel: str | None = None,
        codec: Codec | None = None,
        trace: Trace | StreamTrace | None = None,
        writer: can.Listener | None = None,
        record: bool = True,
        truth: bool = True,
        gateway_rules: Sequence[Rule] | None = None,
        sources: Sequence[Source] = (),
        test_bus: bool = False,
    ) -> None:
        self.setup = setup
        self.codec = codec or Codec()
        self.trace: Trace | StreamTrace = trace if trace is not None else Trace(self.codec)
        self.channel = channel or unique_channel()
        self._buses: list[can.BusABC] = []
        plant_side = "plant" if gateway_rules is not None else ""
        ecu_side = "ecu" if gateway_rules is not None else ""
        plant_bus = self._bus(plant_side, bus)
        self.gateway: Gateway | None = None
        if gateway_rules is not None:
            gw_a, gw_b = self._bus(plant_side, bus), self._bus(ecu_side, bus)
            self.gateway = Gateway(gw_a, gw_b, list(gateway_rules), list(gateway_rules))
            self.gateway.sources_b.extend(sources)
        ecu_bus = self._bus(ecu_side, bus)
        probe = self._bus(ecu_side, bus) if record else None
        self.can_bus = self._bus(ecu_side, bus) if test_bus else None
        plant = build_plant(
            setup.vehicle,
            setup.make_driver(),
            plant_bus,
            self.codec,
            seed=setup.seed,
            truth=truth,
            auth_key=setup.auth_key,
        )
        self.sim = plant.sim
        self.plant = plant.node
        self.truth = plant.truth
        self.ecu = build_ecu(
            setup.calibration,
            ecu_bus,
            self.codec,
            esp=setup.esp,
            ecu=setup.ecu,
            ecu_fmu=setup.ecu_fmu,
            auth_key=setup.auth_key,
        )
        self.recorder = Recorder(probe, self.trace, writer) if probe is not None else None
        nodes: list[Node] = [self.plant]
        if self.gateway is not None:
            nodes += [self.gateway, self.ecu, self.gateway]
        else:
            nodes.append(self.ecu)
        if self.recorder is not None:
            nodes.append(self.recorder)
        self.runner = LockstepRunner(nodes)

    def _bus(self, side: str, kind: str) -> can.BusABC:
        bus = open_lockstep_bus(f"{self.channel}-{side}" if side else self.channel, kind)
        self._buses.append(bus)
        return bus

    @property
    def now(self) -> float:
        """Simulated seconds since the start."""
        return self.runner.clock.now()

    def run(self, seconds: float) -> float:
        """Advance by ``seconds``; returns the new time (s)."""
        return self.runner.run(seconds)

    def close(self) -> None:
        """Shut every bus down (idempotent)."""
        for bus in self._buses:
            bus.shutdown()
        self._buses.clear()
        self.ecu.close()  # an FMU ECU frees its instance

    def __enter__(self) -> LockstepRig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
